import dataclasses
import math

import pytest

from taric.config import CueConfig, MemoryConfig, TaricConfig, TraversabilityConfig


def test_defaults_are_the_papers() -> None:
    config = TaricConfig()
    assert config.cues.top_k == 2
    assert config.cues.tau_vis == 1.5
    assert config.traversability.n_sectors == 10
    assert config.traversability.beta == 0.5
    assert config.traversability.lam == 1.0
    assert config.traversability.tau_trav == 0.7
    memory = config.memory
    assert memory.n_particles == 200
    assert (memory.sigma_proc_m, memory.sigma_obs_px, memory.sigma_init_m) == (0.1, 15.0, 1.0)
    assert memory.min_baseline_m == 0.5
    assert memory.ess_fraction == 0.5
    assert math.degrees(memory.theta_min_rad) == pytest.approx(15.0)
    assert math.degrees(memory.theta_max_rad) == pytest.approx(60.0)
    assert memory.gamma_m2 == 1.0
    assert memory.bootstrap == "robust"


def test_platform_presets() -> None:
    assert TaricConfig.for_platform("scout_mini").traversability.tau_trav == 0.7
    assert TaricConfig.for_platform("go1").traversability.tau_trav == 0.5
    custom = TaricConfig.for_platform("go1", traversability=TraversabilityConfig(n_sectors=12))
    assert (custom.traversability.n_sectors, custom.traversability.tau_trav) == (12, 0.5)
    with pytest.raises(ValueError, match="platform"):
        TaricConfig.for_platform("husky")
    with pytest.raises(TypeError, match="unknown"):
        TaricConfig.for_platform("go1", speed=2.0)


def test_ablation_switches() -> None:
    base = TaricConfig()
    assert base.ablation("full") is base
    assert base.ablation("no_cue_extraction").cues.exploration_cue is False
    assert base.ablation("2d_memory").memory.kind == "2d"
    assert base.ablation("no_grounding").traversability.grounding is False
    assert base.ablation("paper_bootstrap").memory.bootstrap == "paper"
    with pytest.raises(ValueError, match="ablation"):
        base.ablation("no_memory")


def test_configs_are_frozen_and_keyword_only() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        TaricConfig().cues.top_k = 3  # type: ignore[misc]
    with pytest.raises(TypeError):
        CueConfig(3)  # type: ignore[misc]


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: CueConfig(top_k=5), "top_k"),
        (lambda: CueConfig(exploration_grid=(0, 4)), "exploration_grid"),
        (lambda: CueConfig(focus="middle"), "focus"),
        (lambda: TraversabilityConfig(beta=0.0), "beta"),
        (lambda: TraversabilityConfig(tau_trav=1.5), "tau_trav"),
        (lambda: TraversabilityConfig(std_window=0), "std_window"),
        (lambda: MemoryConfig(n_particles=1), "n_particles"),
        (lambda: MemoryConfig(bootstrap="magic"), "bootstrap"),
        (lambda: MemoryConfig(sigma_obs_px=0.0), "sigma_obs_px"),
        (lambda: MemoryConfig(reinit_after=-1), "reinit_after"),
        (lambda: MemoryConfig(reinit_gate_sigmas=0.0), "reinit_gate_sigmas"),
        (lambda: MemoryConfig(theta_min_rad=1.0, theta_max_rad=0.5), "theta_min_rad"),
    ],
)
def test_configs_validate(factory, match) -> None:
    with pytest.raises(ValueError, match=match):
        factory()


def test_sigma_obs_scales_with_image_width() -> None:
    memory = MemoryConfig()
    assert memory.sigma_obs_px_for(640) == pytest.approx(15.0)
    assert memory.sigma_obs_px_for(1280) == pytest.approx(30.0)
    assert memory.sigma_obs_px_for(320) == pytest.approx(7.5)


def test_paper_literal_preset() -> None:
    literal = TaricConfig().ablation("paper_literal")
    assert (literal.cues.focus, literal.memory.bootstrap) == ("coarse", "paper")
    assert TaricConfig().cues.focus == "fine"


def test_stop_config_is_validated() -> None:
    from taric.config import StopConfig

    assert TaricConfig().stop == StopConfig() and StopConfig().range_m < 3.0  # inside the success radius
    for bad in (
        {"range_m": 0.0},
        {"range_m": math.inf},
        {"tile_score": 0.0},
        {"memory_gate_m": -1.0},
        {"memory_gate_m": math.nan},
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            StopConfig(**bad)
    with pytest.raises(ValueError, match="enabled"):
        StopConfig(enabled=1)  # type: ignore[arg-type]
