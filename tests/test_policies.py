"""The benchmark's methods: the registry, each baseline's mechanism on scripted perception results
(hand-computed headings), determinism, and a short simulated episode of every method (the
references' own tests: ``test_reference_policies.py``)."""

import dataclasses
import math

import numpy as np
import pytest

from conftest import CAMERA, ScriptedPerception, make_obs, paved_test_world
from taric.cues import exploration_cue, image_box, tile_boxes
from taric.navigator import PerceptionResult
from taric.policies import METHODS, REFERENCES, Policy, make_policy
from taric.policies.baselines import (
    EzRealNativePolicy,
    EzRealStylePolicy,
    GenieStylePolicy,
    NaviLLMStylePolicy,
    NoMaDNativePolicy,
    NoMaDStylePolicy,
    StreamVLNStylePolicy,
)
from taric.policies.reference import OracleRoutePolicy, TaricOracleExplorationPolicy
from taric.policies.taric import TaricPolicy
from taric.sim.episode import Episode, EpisodeConfig, run_episode
from taric.sim.perception import SimPerception
from taric.sim.world import World

INSTRUCTION = "Deliver the package to the red library entrance. Follow the path along the lawn."
BASELINES = (
    "navillm-style",
    "streamvln-style",
    "ezreal-style",
    "ezreal-native",
    "genie-style",
    "nomad-style",
    "nomad-native",
)
F = 320.0  # focal length, px, of the 640 px, 90 deg test camera (cx = 320)
EXPLORATION = np.array([0.2, 0.9, 0.3, 0.1])  # top-2 strips 1 and 2: region u in [160, 480]
REGION_U0, FINE_W = 160.0, 320.0 / 12  # the 8x12 goal grid over that region
CENTERS_DEG = 40.5 - 9.0 * np.arange(10)  # sector centres, index 0 leftmost
EXPLORATION_REL = math.atan2(320.0 - 240.0, F)  # centre ray of strip 1 (u = 240): 14.04 deg left


def fine_rel(col: int) -> float:
    """Camera-relative yaw of the centre ray of fine goal-tile column ``col`` (pinhole by hand)."""
    return math.atan2(320.0 - (REGION_U0 + (col + 0.5) * FINE_W), F)


def frame(
    x: float = 0.0,
    y: float = 0.0,
    yaw: float = 0.0,
    *,
    goal_tiles=(),
    sectors=None,
    stamp_s: float = 0.0,
    fail=(),
) -> PerceptionResult:
    """A perception result by hand: fine goal tiles (row, col) lit at 0.9 with their mid and coarse
    parents, 0.05 elsewhere; the test exploration scores; sector scores (default all 0.9)."""
    obs = make_obs(x, y, yaw, stamp_s=stamp_s)
    boxes = tile_boxes(image_box(CAMERA), 1, 4)
    coarse, mid, fine = np.full((2, 3), 0.05), np.full((4, 6), 0.05), np.full((8, 12), 0.05)
    for row, col in goal_tiles:
        fine[row, col], mid[row // 2, col // 2], coarse[row // 4, col // 4] = 0.9, 0.9, 0.9
    return PerceptionResult(
        obs=obs,
        exploration_boxes=boxes,
        exploration_scores=EXPLORATION.copy(),
        region=exploration_cue(EXPLORATION, boxes, 2).region,
        pyramid_scores=None if "goal" in fail else (coarse.ravel(), mid.ravel(), fine.ravel()),
        sector_scores=None
        if "sectors" in fail
        else np.full(10, 0.9)
        if sectors is None
        else np.asarray(sectors),
        failures=tuple(fail),
    )


TRUTH_WORLD = paved_test_world()


def build(name: str, perception, *, platform: str, rng: np.random.Generator) -> Policy:
    """``make_policy``, with the ground truth for a reference (the paved test world's door)."""
    truth = {"world": TRUTH_WORLD, "goal_index": 0} if name in REFERENCES else {}
    return make_policy(name, perception, platform=platform, rng=rng, **truth)


def policy(name: str, seed: int = 0, perception=None) -> Policy:
    p = make_policy(
        name, perception or ScriptedPerception(), platform="scout_mini", rng=np.random.default_rng(seed)
    )
    p.reset(INSTRUCTION)
    p.perceive(make_obs(0.0, 0.0, 0.0))  # the camera comes from the first observation
    return p


# -- the registry ---------------------------------------------------------------------------------


def test_methods_are_the_fourteen_names_in_order() -> None:
    expected = (
        "taric",
        "taric-paper",
        "taric-no-cue-extraction",
        "taric-2d-memory",
        "taric-no-grounding",
        *BASELINES,
        "oracle-route",
        "taric-oracle-exploration",
    )
    assert expected == METHODS
    assert METHODS[-2:] == REFERENCES


def test_variants_are_taric_with_its_additions_on_request() -> None:
    from taric.config import ADDITIONS
    from taric.policies import VARIANTS

    assert not set(VARIANTS) & set(METHODS)
    assert len(VARIANTS) == 2 * len(ADDITIONS) + 3
    assert VARIANTS["taric-paper+near-field"] == "paper_plus_near_field"
    assert VARIANTS["taric+drift-aware"] == "full_plus_drift_aware"


def test_taric_without_its_additions_differs_from_taric_only_by_the_evidence_floor() -> None:
    """``taric-no-additions`` is ``taric`` with the one addition it has on by default switched off."""
    taric = build("taric", ScriptedPerception(), platform="scout_mini", rng=np.random.default_rng(0))
    bare = build(
        "taric-no-additions", ScriptedPerception(), platform="scout_mini", rng=np.random.default_rng(0)
    )
    assert taric.config.gate.evidence_floor is not None and bare.config.gate.evidence_floor is None
    floor = build("taric+floor", ScriptedPerception(), platform="scout_mini", rng=np.random.default_rng(0))
    assert floor.config == taric.config  # the floor is the default: the variant is kept for old runs
    assert bare.config == dataclasses.replace(
        taric.config, gate=dataclasses.replace(taric.config.gate, evidence_floor=None)
    )


@pytest.mark.parametrize("platform, tau", [("scout_mini", 0.7), ("go1", 0.5)])
def test_make_policy_builds_every_method_for_the_platform(platform: str, tau: float) -> None:
    classes = {
        "navillm-style": NaviLLMStylePolicy,
        "streamvln-style": StreamVLNStylePolicy,
        "ezreal-style": EzRealStylePolicy,
        "ezreal-native": EzRealNativePolicy,
        "genie-style": GenieStylePolicy,
        "nomad-style": NoMaDStylePolicy,
        "nomad-native": NoMaDNativePolicy,
        "oracle-route": OracleRoutePolicy,
        "taric-oracle-exploration": TaricOracleExplorationPolicy,
    }
    for name in METHODS:
        p = build(name, ScriptedPerception(), platform=platform, rng=np.random.default_rng(0))
        assert isinstance(p, Policy) and p.name == name
        assert isinstance(p, classes.get(name, TaricPolicy))
        assert p.config.traversability.tau_trav == tau
    config = {
        n: build(n, ScriptedPerception(), platform=platform, rng=np.random.default_rng(0)).config
        for n in METHODS
    }
    assert config["taric"].memory.bootstrap == "robust" and config["taric-paper"].memory.bootstrap == "paper"
    assert not config["taric-no-cue-extraction"].cues.exploration_cue
    assert config["taric-2d-memory"].memory.kind == "2d"
    assert not config["taric-no-grounding"].traversability.grounding
    for name in (*BASELINES, *REFERENCES):  # the full system's cue and sector settings
        assert config[name] == config["taric"]


def test_make_policy_rejects_bad_input() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"unknown method 'taric-v2'.*navillm-style.*nomad-style"):
        make_policy("taric-v2", ScriptedPerception(), platform="go1", rng=rng)
    with pytest.raises(ValueError, match="NoMaD"):
        make_policy("NoMaD", ScriptedPerception(), platform="go1", rng=rng)  # the *-style name only
    with pytest.raises(TypeError, match="method name"):
        make_policy(3, ScriptedPerception(), platform="go1", rng=rng)
    with pytest.raises(ValueError, match="platform"):
        make_policy("taric", ScriptedPerception(), platform="husky", rng=rng)
    with pytest.raises(TypeError, match="rng"):
        make_policy("nomad-style", ScriptedPerception(), platform="go1", rng=0)
    with pytest.raises(TypeError, match="perception"):
        make_policy("navillm-style", object(), platform="go1", rng=rng)


@pytest.mark.parametrize("name", METHODS)
def test_every_method_asks_the_same_perception_questions(name: str) -> None:
    perception = ScriptedPerception()
    p = build(name, perception, platform="go1", rng=np.random.default_rng(0))
    p.reset(INSTRUCTION)
    guidance = p.act(make_obs(10.0, 60.0, 0.0))  # the references: the route runs straight ahead
    expected = (
        ["goal", "sectors"] if name == "taric-no-cue-extraction" else ["exploration", "goal", "sectors"]
    )
    if name == "oracle-route":  # the ground-truth route needs no model call
        expected = []
    assert perception.calls == expected
    assert guidance.heading_rad is not None and not guidance.turn_in_place
    assert p.stats.steps == 1 and p.stats.perception_failures == 0


@pytest.mark.parametrize("name", [m for m in METHODS if m != "oracle-route"])  # it asks nothing
def test_every_method_counts_perception_failures_and_keeps_going(name: str) -> None:
    perception = ScriptedPerception(fail={"parse", "goal"})
    p = build(name, perception, platform="scout_mini", rng=np.random.default_rng(0))
    p.reset(INSTRUCTION)
    for i in range(3):
        guidance = p.act(make_obs(float(i), 0.0, 0.0, stamp_s=float(i)))
        assert not guidance.perception_ok and not guidance.visible
    assert p.stats.failures["parse"] == 1 and p.stats.failures["goal"] == 3
    assert p.stats.perception_failures == 4 and p.stats.steps == 3
    p.reset(INSTRUCTION)  # counters restart with the episode
    assert p.stats.steps == 0 and p.stats.failures["goal"] == 0 and p.stats.failures["parse"] == 1


def test_taric_policy_stats_carry_every_navigator_counter() -> None:
    """The benchmark records the policy's stats: each NavigatorStats field must come through."""
    import dataclasses

    perception = ScriptedPerception(goal_visible=True)
    p = make_policy("taric", perception, platform="scout_mini", rng=np.random.default_rng(0))
    p.reset(INSTRUCTION)
    for i in range(3):
        p.act(make_obs(float(i), 0.0, 0.0, stamp_s=float(i)))
    navigator = p._navigator
    navigator.stats.memory_releases, navigator.stats.stale_views = 2, 5  # every counter non-default
    for field in dataclasses.fields(navigator.stats):
        assert getattr(p.stats, field.name) == getattr(navigator.stats, field.name), field.name


@pytest.mark.parametrize("name", BASELINES)
def test_baselines_enforce_the_call_order(name: str) -> None:
    p = make_policy(name, ScriptedPerception(), platform="go1", rng=np.random.default_rng(0))
    with pytest.raises(RuntimeError, match="reset"):
        p.perceive(make_obs(0.0, 0.0, 0.0))
    p.reset(INSTRUCTION)
    result = p.perceive(make_obs(0.0, 0.0, 0.0))
    with pytest.raises(RuntimeError, match="update"):
        p.guide(make_obs(0.0, 0.0, 0.0).world_from_base)
    with pytest.raises(TypeError, match="PerceptionResult"):
        p.update(make_obs(0.0, 0.0, 0.0))
    p.update(result)
    with pytest.raises(ValueError, match="world_from_base"):
        p.guide(np.eye(3))


# -- NaviLLM-style: frame-wise, no memory -----------------------------------------------------------


def test_navillm_style_follows_each_frame_alone() -> None:
    p = policy("navillm-style")
    g = p.update(frame(yaw=0.3, goal_tiles=[(3, 5)]))
    assert (g.mode, g.visible) == ("goal", True)
    assert g.bearing_rad == pytest.approx(0.3 + fine_rel(5)) and g.heading_rad == pytest.approx(g.bearing_rad)
    g = p.update(frame(yaw=0.3, stamp_s=1.0))  # the goal is gone: nothing of it is kept
    assert (g.mode, g.visible) == ("exploration", False)
    assert g.heading_rad == pytest.approx(0.3 + EXPLORATION_REL)
    fresh = policy("navillm-style").update(frame(yaw=0.3, stamp_s=1.0))
    assert fresh.heading_rad == pytest.approx(g.heading_rad)  # history changes nothing
    assert g.memory_mean is None and g.cone_half_angle_rad is None


SECTORS = np.array([0.75, 0.8, 0.85, 0.1, 0.72, 0.72, 0.95, 0.8, 0.75, 0.71])
"""Sector 3 (centre 13.5 deg, holding the exploration bearing at 14.04 deg) blocked; the closest
traversable sector is 2 (22.5 deg); the safest is 6 (-13.5 deg)."""


def test_navillm_style_grounds_with_g_snapping_to_the_closest_traversable_sector() -> None:
    g = policy("navillm-style").update(frame(sectors=SECTORS))
    assert g.bearing_rad == pytest.approx(EXPLORATION_REL)
    assert math.degrees(g.heading_rad) == pytest.approx(22.5)


# -- GPT-4o+GeNie-style: reject-only feasibility ----------------------------------------------------


def test_genie_style_keeps_a_feasible_bearing_and_vetoes_to_the_safest_sector() -> None:
    g = policy("genie-style").update(frame(yaw=-0.2, goal_tiles=[(3, 5)]))
    assert g.mode == "goal" and g.heading_rad == pytest.approx(-0.2 + fine_rel(5))  # feasible: unchanged
    g = policy("genie-style").update(frame(sectors=SECTORS))
    assert g.bearing_rad == pytest.approx(EXPLORATION_REL)
    # the nearest branch is sectors 0-2 (its right edge 18 deg is 4 deg from the bearing); its safest
    # sector is 2 (the overall safest, 6, lies in the farther branch): test_baseline_mechanisms.py
    assert math.degrees(g.heading_rad) == pytest.approx(22.5)
    # equally safe sectors: the one nearer straight ahead (4.5 deg left beats 31.5 deg left)
    tie = np.array([0.9, 0.9, 0.1, 0.1, 0.9, 0.1, 0.1, 0.1, 0.1, 0.1])
    assert math.degrees(policy("genie-style").update(frame(sectors=tie)).heading_rad) == pytest.approx(4.5)


@pytest.mark.parametrize("name", BASELINES)
def test_nothing_traversable_turns_in_place_by_a_field_of_view_towards_the_bearing(name: str) -> None:
    g = policy(name).update(frame(yaw=1.0, sectors=np.full(10, 0.2)))
    assert g.heading_rad is None and g.turn_in_place
    # every bearing here is left of (navillm, streamvln, ezreal-style, genie: 14 deg) or straight ahead
    # of (ezreal-native, both nomads; rel 0 counts as left) the camera: turn left by the field of view
    assert g.turn_target_rad == pytest.approx(1.0 + math.pi / 2)


# -- StreamVLN-style, EzReal-native, NoMaD-native and GeNIE-style's branches: test_baseline_mechanisms.py


# -- EzReal-style: keyframe heading memory ----------------------------------------------------------


def test_ezreal_style_averages_the_last_five_goal_headings() -> None:
    p = policy("ezreal-style")
    g = p.update(frame())
    assert g.mode == "exploration" and g.heading_rad == pytest.approx(EXPLORATION_REL)  # no keyframe yet
    cols = [0, 2, 4, 5, 7, 9]
    for i, col in enumerate(cols):
        g = p.update(frame(goal_tiles=[(3, col)], stamp_s=1.0 + i))
        assert g.mode == "goal" and g.heading_rad == pytest.approx(fine_rel(col))
    assert p.keyframe_headings_rad == pytest.approx([fine_rel(c) for c in cols[1:]])
    kept = [fine_rel(c) for c in cols[1:]]  # the oldest (col 0) dropped
    mean = math.atan2(sum(math.sin(a) for a in kept), sum(math.cos(a) for a in kept))
    g = p.update(frame(stamp_s=10.0))
    assert (
        g.mode == "memory" and g.bearing_rad == pytest.approx(mean) and g.heading_rad == pytest.approx(mean)
    )
    # a sideways detour of 50 m changes nothing: the memory is a direction, blind to translation
    g = p.update(frame(x=0.0, y=50.0, stamp_s=11.0))
    assert g.bearing_rad == pytest.approx(mean)
    # the robot turned 1.2 rad: the stored heading is rotated with odometry, now out of view -> turn to it
    # (a hand-set frame this far from the command is first skipped once as a stale view)
    skipped = p.update(frame(yaw=1.2, stamp_s=12.0))
    assert p.stats.stale_views == 1 and skipped.stamp_s == 11.0
    g = p.update(frame(yaw=1.2, stamp_s=12.5))
    assert g.bearing_rad == pytest.approx(mean)
    assert (
        g.turn_in_place and g.turn_target_rad == pytest.approx(mean) and g.heading_rad == pytest.approx(mean)
    )


# -- NoMaD-style: undirected exploration, homing when near ---------------------------------------------


def test_nomad_style_explores_with_seeded_persistent_headings_among_traversable_sectors() -> None:
    p = policy("nomad-style", seed=7)
    replica = np.random.default_rng(7)
    g = p.update(frame(goal_tiles=[(3, 5)]))  # a far goal (one tile) is ignored
    first = int(replica.integers(10))
    assert (g.mode, g.visible) == ("exploration", True)
    assert math.degrees(g.heading_rad) == pytest.approx(CENTERS_DEG[first])
    g = p.update(frame(stamp_s=1.0))  # still traversable: kept, no draw
    assert math.degrees(g.heading_rad) == pytest.approx(CENTERS_DEG[first])
    scores = np.full(10, 0.9)
    scores[first] = 0.0
    g = p.update(frame(sectors=scores, stamp_s=2.0))  # blocked: a new draw among the 9 traversable
    candidates = [i for i in range(10) if i != first]
    second = candidates[int(replica.integers(9))]
    assert math.degrees(g.heading_rad) == pytest.approx(CENTERS_DEG[second])


def test_nomad_style_homes_only_on_a_goal_visible_nearby() -> None:
    p = policy("nomad-style", seed=1)
    near = [(2, 5), (3, 5)]  # two fine tiles: near
    g = p.update(frame(yaw=0.4, goal_tiles=near))
    assert g.mode == "goal" and g.heading_rad == pytest.approx(0.4 + fine_rel(5))
    assert p.goal_near(p.read_cues(frame(goal_tiles=near))) and not p.goal_near(
        p.read_cues(frame(goal_tiles=[(3, 5)]))
    )
    g = p.update(frame(yaw=0.4, stamp_s=1.0))  # lost: the exploration heading continues from the goal bearing
    assert g.mode == "exploration" and g.heading_rad == pytest.approx(0.4 + fine_rel(5))
    assert p.exploration_heading_rad == pytest.approx(0.4 + fine_rel(5))


# -- determinism and a simulated episode ---------------------------------------------------------------


def scripted_run(name: str, seed: int) -> list[tuple]:
    p = policy(name, seed=seed)
    out = []
    for i in range(12):
        sectors = np.roll(SECTORS, i) if i % 3 else np.full(10, 0.9)
        tiles = [(2, 5), (3, 5)] if i in (4, 5) else [(3, i % 12)] if i % 4 == 0 else []
        g = p.update(frame(x=i, yaw=0.05 * i, goal_tiles=tiles, sectors=sectors, stamp_s=float(i)))
        out.append((g.mode, g.heading_rad, g.turn_in_place, g.turn_target_rad))
    return out


@pytest.mark.parametrize("name", BASELINES)
def test_same_seed_same_guidance(name: str) -> None:
    assert scripted_run(name, 3) == scripted_run(name, 3)


def test_nomad_style_guidance_depends_on_its_seed() -> None:
    # (its draws are those of its own generator: see the exploration test's replica)
    assert scripted_run("nomad-style", 4) != scripted_run("nomad-style", 3)


@pytest.fixture(scope="module")
def world() -> World:
    return paved_test_world()


SHORT = EpisodeConfig(image_width_px=160, image_height_px=120, time_budget_s=20.0, perception_jitter_s=0.3)
EPISODE = Episode(
    scene="test",
    scene_seed=0,
    index=0,
    platform="scout_mini",
    start_xy_yaw=(200.0, 60.0, 0.3),
    goal_index=0,
    instruction="Go to the red library entrance. Follow the road.",
    goal_phrase="red library entrance",
    exploration_phrase="Follow the road.",
    shortest_path_m=51.0,
)


@pytest.mark.parametrize("name", METHODS)
def test_every_method_runs_a_short_simulated_episode(world: World, name: str) -> None:
    def run():
        perception = SimPerception(world, np.random.default_rng(5))
        p = build(name, perception, platform=EPISODE.platform, rng=np.random.default_rng(6))
        return run_episode(world, EPISODE, p, np.random.default_rng(7), SHORT), p

    result, p = run()
    assert result.termination in ("success", "takeover", "timeout")
    assert result.perception_updates >= 5 and p.stats.steps == result.perception_updates
    assert result.path_length_m > 1.0  # it drove
    modes = {"none", "oracle"} if name == "oracle-route" else {"none", "goal", "memory", "exploration"}
    assert {s.mode for s in result.steps} <= modes
    again, _ = run()
    assert [s.xy_m for s in again.steps] == [s.xy_m for s in result.steps]  # same seeds, same episode


def test_grounded_guidance_carries_the_cues_the_grounding_and_the_profile() -> None:
    from types import SimpleNamespace

    from taric.reading import grounded_guidance
    from taric.traversability import TraversabilityConfig, TraversabilityProfile

    profile = TraversabilityProfile(4, TraversabilityConfig(n_sectors=4))
    profile.update(np.array([0.9, 0.2, 0.8, 1.0]))
    cues = SimpleNamespace(stamp_s=12.5, visible=True, focus_px=np.array([320.0, 200.0]), perception_ok=False)
    traversable = profile.traversable_mask()
    g = grounded_guidance(cues, "goal", 0.3, (0.25, False, None), profile, traversable)
    assert (g.stamp_s, g.visible, g.mode, g.bearing_rad, g.heading_rad) == (12.5, True, "goal", 0.3, 0.25)
    assert (g.turn_in_place, g.turn_target_rad, g.perception_ok) == (False, None, False)
    np.testing.assert_array_equal(g.focus_px, [320.0, 200.0])
    np.testing.assert_array_equal(g.sector_mean, profile.mean)
    np.testing.assert_array_equal(g.sector_std, profile.std)
    assert g.traversable is traversable and g.memory_mean is None and g.cone_half_angle_rad is None
    turning = grounded_guidance(
        cues,
        "memory",
        1.2,
        (None, True, 1.0),
        profile,
        traversable,
        memory_mean=np.zeros(3),
        memory_uncertainty=2.0,
        cone_half_angle_rad=0.4,
    )
    assert turning.heading_rad is None and turning.turn_in_place and turning.turn_target_rad == 1.0
    assert (turning.memory_uncertainty, turning.cone_half_angle_rad) == (2.0, 0.4)
    np.testing.assert_array_equal(turning.memory_mean, np.zeros(3))
