"""Reports: aggregation by hand-computed answers, the paper's table layout, figures from a real run."""

import argparse
import json
import math

import numpy as np
import pytest
from PIL import Image

from taric.eval.cli import register
from taric.eval.episode_sets import EpisodeSetParams
from taric.eval.report import (
    ablation_table,
    aggregate,
    cfsr_curve,
    diagnostics,
    diagnostics_table,
    format_cell,
    grass_share,
    main_table,
    net_progress,
    write_report,
)
from taric.eval.runner import BenchmarkConfig, SceneSpec, read_results, run_benchmark, run_episode_set
from taric.sim.episode import EpisodeConfig
from taric.sim.perception import SimPerceptionConfig
from taric.sim.scenes import GENERATOR_VERSION
from taric.sim.world import Terrain


def record(
    method, seed, episode, *, success, spl=0.0, cue_free=False, survival=0.0, scene="wild", oracle=None
):
    """A result line; ``oracle`` given: a self-stop run's line with its oracle-stop success (an
    oracle-stop SPL of 0.5 where it is one), else a line of a run before self-stop."""
    line = {
        "method": method,
        "scene": scene,
        "seed": seed,
        "episode": episode,
        "success": success,
        "spl": spl,
        "ended_cue_free": cue_free,
        "survival_m": survival,
    }
    if oracle is not None:
        line.update(stop_rule="self", oracle_success=oracle, oracle_spl=max(spl, 0.5) if oracle else 0.0)
    return line


RECORDS = [
    # seed 0: 1 success of 2, the failure ended cue-free after 30 m of survival
    record("taric", 0, 0, success=True, spl=0.8, oracle=True),
    record("taric", 0, 1, success=False, cue_free=True, survival=30.0, oracle=True),  # passed the goal
    # seed 1: 0 of 2, failures survived 60 m (cue-free end) and 5 m (cue-available end)
    record("taric", 1, 0, success=False, cue_free=True, survival=60.0),
    record("taric", 1, 1, success=False, cue_free=False, survival=5.0),
    # a baseline with one seed only
    record("nomad-style", 0, 0, success=False, cue_free=True, survival=12.0),
    record("nomad-style", 0, 1, success=False, cue_free=True, survival=0.0),
]


def test_aggregate_by_hand():
    summary = aggregate(RECORDS)
    taric = summary[("wild", "taric")]
    assert taric["seeds"] == 2 and taric["episodes"] == 2 and taric["missing"] == 0
    # SR per seed 0.5, 0.0 -> mean 0.25, sample std sqrt(0.125)
    assert taric["sr"] == pytest.approx((0.25, math.sqrt(0.125)))
    assert taric["spl"] == pytest.approx((0.2, math.sqrt(0.08)))  # 0.4, 0.0
    # oracle stop: seed 0 reached both goals, seed 1 none (a line without the field: its success)
    assert taric["sr_oracle"] == pytest.approx((0.5, math.sqrt(0.5)))
    assert taric["spl_oracle"] == pytest.approx((0.325, math.sqrt(2 * 0.325**2)))  # (0.8 + 0.5) / 2, 0
    assert taric["fail_at_cf"] == pytest.approx((0.75, math.sqrt(0.125)))  # 1.0, 0.5
    assert taric["cfsr@10"] == pytest.approx((0.75, math.sqrt(0.125)))  # 1.0, 0.5
    assert taric["cfsr@25"] == pytest.approx((0.75, math.sqrt(0.125)))  # 1.0 (30 m), 0.5 (60 m)
    assert taric["cfsr@50"] == pytest.approx((0.25, math.sqrt(0.125)))  # 0.0, 0.5
    nomad = summary[("wild", "nomad-style")]
    assert nomad["sr"][0] == 0.0 and math.isnan(nomad["sr"][1])  # one seed: no spread
    assert nomad["cfsr@10"][0] == 0.5 and nomad["fail_at_cf"][0] == 1.0


def test_incomplete_seeds_are_left_out_and_counted():
    summary = aggregate(RECORDS[:3], n_episodes=2)  # taric seed 1 has 1 of 2 episodes
    assert summary[("wild", "taric")]["seeds"] == 1 and summary[("wild", "taric")]["missing"] == 1
    assert summary[("wild", "taric")]["sr"][0] == 0.5


def test_seed_without_failures_leaves_failure_metrics_undefined():
    summary = aggregate([record("taric", 0, 0, success=True, spl=1.0)])
    assert summary[("wild", "taric")]["sr"][0] == 1.0
    assert math.isnan(summary[("wild", "taric")]["fail_at_cf"][0])
    assert format_cell("fail_at_cf", summary[("wild", "taric")]["fail_at_cf"]) == "-"


def test_cells_are_percent_or_unitless_as_in_the_paper():
    assert format_cell("sr", (0.41, 0.04)) == "41.0 ± 4.0"
    assert format_cell("spl", (0.351, 0.031)) == "0.35 ± 0.03"
    assert format_cell("cfsr@50", (0.52, math.nan)) == "52.0"
    assert format_cell("sr", (0.41, 0.04), latex=True) == r"41.0$\pm$4.0"
    assert format_cell("sr", None, latex=True) == "--"


def test_cfsr_curve_falls_with_distance():
    curves = cfsr_curve(RECORDS, [0.0, 10.0, 50.0, 100.0])
    np.testing.assert_allclose(curves[("wild", "taric")], [1.0, 0.75, 0.25, 0.0])
    assert np.all(np.diff(curves[("wild", "nomad-style")]) <= 0)


def test_tables_follow_the_paper_layout():
    records = [
        *RECORDS,
        record("taric-2d-memory", 0, 0, success=False, cue_free=True, survival=1.0),
        record("taric-2d-memory", 0, 1, success=False, cue_free=True, survival=1.0),
    ]
    summary = aggregate(records)
    markdown, latex = main_table(summary, ["wild"])
    rows = [line for line in markdown.splitlines() if line.startswith("| ") and "---" not in line]
    assert rows[0].startswith(
        "| Method | wild SR ↑ | wild SR (oracle stop) ↑ | wild SPL ↑ | wild Fail@CF ↓ | wild CFSR@10 ↑"
    )
    assert [r.split(" | ")[0] for r in rows[1:]] == ["| nomad-style", "| TARIC (ours)"]  # ablation apart
    assert "| TARIC (ours) | 25.0 ± 35.4 | 50.0 ± 70.7 | 0.20 ± 0.28 | 75.0 ± 35.4 |" in markdown
    assert "not the paper's numbers" in markdown
    assert r"\multicolumn{7}{c}{Wild}" in latex and r"25.0$\pm$35.4" in latex and r"\toprule" in latex
    ablation, _ = ablation_table(summary, ["wild"])
    assert "| w/o 3D Cue Memory | 0.0 | 0.0 | 0.00 | 100.0 | 0.0 |" in ablation
    assert "| Full system | 25.0 ± 35.4 | 50.0 ± 70.7 | 0.20 ± 0.28 | 75.0 ± 35.4 | 25.0 ± 35.4 |" in ablation
    assert "w/o Cue Extraction" not in ablation  # not run
    assert "mean ± std over 1/2 seeds of 2 episodes" in markdown  # nomad-style has one seed
    one_seed, _ = main_table(aggregate([r for r in records if r["seed"] == 0]), ["wild"])
    assert "one seed (no std) of" in one_seed and "±" not in one_seed


def test_references_come_last_labelled_as_references():
    references = [
        record(name, 0, e, success=name == "oracle-route", spl=0.9 if name == "oracle-route" else 0.0)
        for name in ("taric-oracle-exploration", "oracle-route")
        for e in (0, 1)
    ]
    summary = aggregate([*references, *RECORDS])
    markdown, latex = main_table(summary, ["wild"])
    rows = [line.split(" | ")[0] for line in markdown.splitlines() if line.startswith("| ")][1:]
    assert rows == [
        "| nomad-style",
        "| TARIC (ours)",
        "| Oracle route (reference)",
        "| TARIC + oracle exploration (reference)",
    ]
    assert "| Oracle route (reference) | 100.0 | 100.0 | 0.90 |" in markdown
    assert "References (listed last) use the ground truth" in markdown
    body = latex.splitlines()
    rule = body.index(r"\midrule", body.index(r"\midrule") + 1)  # the references' own rule
    assert body[rule - 1].startswith("TARIC (ours)") and body[rule + 1].startswith("Oracle route")
    plain, plain_latex = main_table(aggregate(RECORDS), ["wild"])
    assert "reference" not in plain and plain_latex.count(r"\midrule") == 1
    diagnosis = diagnostics_table(
        diagnostics(
            [
                {**r, "platform": "scout_mini", "termination": "success" if r["success"] else "timeout",
                 "final_distance_m": 1.0, "mode_steps": {}, "visible_steps": 0}
                for r in [*references, *RECORDS]
            ],
            {("wild", "scout_mini", e): 100.0 for e in (0, 1)},
        ),
        ["wild"],
    )  # fmt: skip
    names = [line.split(" | ")[1] for line in diagnosis.splitlines() if line.startswith("| wild")]
    assert names[-2:] == ["Oracle route (reference)", "TARIC + oracle exploration (reference)"]
    assert "References (listed last)" in diagnosis


def test_net_progress_known_values():
    assert net_progress(800.0, 0.0) == 1.0
    assert net_progress(800.0, 800.0) == 0.0
    assert net_progress(800.0, 200.0) == pytest.approx(0.75)
    assert net_progress(800.0, 1000.0) == pytest.approx(-0.25)  # ended farther than it started
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="start_distance_m"):
            net_progress(bad, 10.0)


def test_diagnostics_by_hand():
    def unit(method, episode, seed, termination, final_m, goal_steps, visible_steps):
        return {
            "method": method, "scene": "wild", "platform": "scout_mini", "episode": episode, "seed": seed,
            "termination": termination, "final_distance_m": final_m,
            "mode_steps": {"goal": goal_steps, "exploration": 5}, "visible_steps": visible_steps,
        }  # fmt: skip

    records = [
        unit("taric", 0, 0, "success", 2.0, 30, 25),
        unit("taric", 0, 1, "stuck", 900.0, 200, 0),
        unit("taric", 1, 0, "timeout", 300.0, 0, 0),
        unit("nomad-style", 0, 0, "takeover", 500.0, 1, 4),
    ]
    starts = {("wild", "scout_mini", 0): 1000.0, ("wild", "scout_mini", 1): 600.0}
    rows = diagnostics(records, starts)
    taric = rows[("wild", "taric")]
    assert taric["units"] == 3
    assert (taric["success"], taric["takeover"], taric["stuck"], taric["timeout"]) == pytest.approx(
        (1 / 3, 0.0, 1 / 3, 1 / 3)
    )
    assert taric["median_progress"] == pytest.approx(0.5)  # progress 0.998, 0.1, 0.5
    assert (taric["goal_steps"], taric["visible_steps"]) == (230, 25)
    assert rows[("wild", "nomad-style")]["takeover"] == 1.0
    with pytest.raises(ValueError, match="unknown termination 'lost'"):
        diagnostics([dict(records[0], termination="lost")], starts)
    unknown_end = dict(records[2], final_distance_m=None)  # a non-finite distance is written as null
    assert diagnostics([unknown_end], starts)[("wild", "taric")]["timeout"] == 1.0
    table = diagnostics_table(rows, ["wild"])
    assert "| wild | TARIC (ours) | 3 | 33 % | 0 % | 0 % | 33 % | 33 % | +0.50 | 230 | 25 |" in table
    stopped_short = diagnostics([unit("genie-style", 0, 0, "false-stop", 40.0, 2, 2)], starts)
    assert stopped_short[("wild", "genie-style")]["false-stop"] == 1.0
    assert "Our simulator, not the paper's numbers." in table


def test_grass_share_of_a_path(tmp_path):
    from taric.sim.world import NO_OBJECT, World

    terrain = np.full((20, 40), Terrain.PAVED, dtype=np.uint8)
    terrain[:, 20:] = Terrain.GRASS  # x >= 10 m
    world = World(
        name="t",
        seed=0,
        cell_m=0.5,
        origin_m=(0.0, 0.0),
        terrain=terrain,
        ground_m=np.zeros(terrain.shape, np.float32),
        top_m=np.zeros(terrain.shape, np.float32),
        object_id=np.full(terrain.shape, NO_OBJECT, np.int32),
        objects=[],
    )
    assert grass_share(world, np.array([[1.0, 5.0], [9.0, 5.0], [15.0, 5.0], [19.0, 5.0]])) == pytest.approx(
        10.0 / 18.0
    )
    assert grass_share(world, np.array([[1.0, 5.0]])) == 0.0


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    config = BenchmarkConfig(
        scenes=("wild",),
        methods=("taric", "taric-2d-memory"),
        seeds=(0, 1),
        n_episodes=2,
        episode=EpisodeConfig(image_width_px=160, image_height_px=120, time_budget_s=15.0),
        episode_set=EpisodeSetParams(min_distance_m=100.0, max_distance_m=250.0),
        scene=SceneSpec(size_m=600.0, cache_dir=str(tmp_path_factory.mktemp("scenes"))),
    )
    out = tmp_path_factory.mktemp("run")
    run_benchmark(config, out, workers=1, progress=False)
    return out


def test_report_of_a_real_run(run_dir, tmp_path):
    output = write_report(run_dir, tmp_path, episode=("wild", 1), seed=1, iou_views=3)
    names = {p.name for p in output.files}
    assert {"table_main.md", "table_main.tex", "table_ablation.md", "table_iou.md", "summary.json"} <= names
    assert "table_diagnostics.md" in names
    assert {"cfsr_vs_distance.png", "trajectories-wild-e1-s1.png", "platform-wild-e1-s1.png"} <= names
    summary = json.loads((tmp_path / "summary.json").read_text())
    expected = aggregate(read_results(run_dir))[("wild", "taric")]
    assert summary["wild/taric"]["sr"][0] == pytest.approx(expected["sr"][0])
    assert summary["wild/taric"]["seeds"] == 2
    diagnosis = summary["diagnostics"]["wild/taric"]
    assert diagnosis["units"] == len([r for r in read_results(run_dir) if r["method"] == "taric"])
    assert sum(diagnosis[name] for name in ("success", "takeover", "stuck", "timeout")) == pytest.approx(1.0)
    assert -1.0 < diagnosis["median_progress"] <= 1.0
    table = (tmp_path / "table_main.md").read_text()
    assert "| TARIC (ours) | " + format_cell("sr", expected["sr"]) in table
    assert "| w/o 3D Cue Memory |" in (tmp_path / "table_ablation.md").read_text()
    shares = summary["platform_grass_share"]
    assert 0.0 <= shares["go1"] <= 1.0 and 0.0 <= shares["scout_mini"] <= 1.0
    iou = summary["iou"]["wild"]
    assert set(iou) == {"sector oracle", "SimPerception (qwen3-vl-4b)"}
    assert 0.0 <= iou["sector oracle"]["iou"] <= 1.0
    # every platform on its own views, the run's platform the same as the table above, and both
    # pooled by pixels: between the two
    by_platform = summary["iou_by_platform"]["wild"]
    assert set(by_platform) == {"scout_mini", "go1", "both"}
    for name in iou:
        assert by_platform["scout_mini"][name] == iou[name]
        values = sorted(by_platform[p][name]["iou"] for p in ("scout_mini", "go1"))
        assert values[0] <= by_platform["both"][name]["iou"] <= values[1]
    wide = (tmp_path / "table_iou_platforms.md").read_text()
    assert "| wild, scout_mini (tau 0.7) | wild, go1 (tau 0.5) | wild, both platforms |" in wide
    assert {"table_iou_platforms.md", "table_iou_platforms.tex"} <= names
    # the task: the episode set's mix of starts and the perception profile, as recorded
    task = summary["task"]["wild/scout_mini"]
    episodes = run_episode_set(run_dir, "wild", "scout_mini").head(2)
    assert task["n_episodes"] == 2
    assert task["cue_available_starts"] == sum(e.cue_available_start for e in episodes)
    assert task["perception"] == f"qwen3-vl-4b ({SimPerceptionConfig().fingerprint()})"
    assert task["generator_version"] == GENERATOR_VERSION
    assert "| wild/scout_mini | 2 |" in (tmp_path / "table_task.md").read_text()
    assert "cue-available starts; perception qwen3-vl-4b" in output.text()
    for name in ("cfsr_vs_distance.png", "trajectories-wild-e1-s1.png", "platform-wild-e1-s1.png"):
        with Image.open(tmp_path / name) as image:
            pixels = np.asarray(image.convert("RGB"))
        assert pixels.shape[0] > 200 and pixels.std() > 10  # a drawn figure, not a blank canvas


def test_report_of_some_seeds_only(run_dir, tmp_path):
    output = write_report(run_dir, tmp_path, seeds=[1], figures=False, iou_views=0)
    summary = json.loads((tmp_path / "summary.json").read_text())
    only = [r for r in read_results(run_dir) if r["seed"] == 1]
    expected = aggregate(only)[("wild", "taric")]
    assert summary["wild/taric"]["seeds"] == 1 and summary["wild/taric"]["sr"][0] == expected["sr"][0]
    assert summary["diagnostics"]["wild/taric"]["units"] == len([r for r in only if r["method"] == "taric"])
    assert "one seed (no std)" in (tmp_path / "table_main.md").read_text()
    assert {p.name for p in output.files} >= {"table_main.md", "table_diagnostics.md"}
    with pytest.raises(
        ValueError, match=r"seeds must be some of the run's seeds \[0, 1\], actual value: \[5\]"
    ):
        write_report(run_dir, tmp_path, seeds=[5], figures=False, iou_views=0)


def test_report_of_a_missing_episode_names_it(run_dir, tmp_path):
    with pytest.raises(ValueError, match="no episode 9"):
        write_report(run_dir, tmp_path, episode=("wild", 9), iou_views=0)


def test_report_flags():
    root = argparse.ArgumentParser(prog="taric")
    register(root.add_subparsers(dest="command", required=True))
    args = root.parse_args(["report", "runs/x", "--episode", "wild:3", "--seed", "2", "--iou-views", "0"])
    assert (args.run_dir, args.episode, args.seed, args.iou_views) == ("runs/x", "wild:3", 2, 0)
    assert args.seeds is None and root.parse_args(["report", "x", "--seeds", "0,2"]).seeds == (0, 2)
    assert args.run.__name__ == "_report"


def test_beyond_table_rows_takeovers_and_gate_precision_by_hand() -> None:
    from taric.eval.report import beyond_table

    def unit(method, termination, goal, hit):
        return {
            "scene": "wild",
            "method": method,
            "termination": termination,
            "mode_steps": {"goal": goal, "exploration": 3},
            "goal_visible_steps": hit,
        }

    records = [
        unit("taric-paper", "takeover", 4, 1),
        unit("taric-paper", "timeout", 6, 0),
        unit("taric-paper+near-field", "stuck", 0, 0),
        unit("taric-paper+near-field", "success", 10, 10),
    ]
    cell = {"sr": (0.5, 0.0), "spl": (0.25, 0.0), "fail_at_cf": (1.0, 0.0), "cfsr@50": (0.0, 0.0)}
    summary = {("wild", "taric-paper"): cell, ("wild", "taric-paper+near-field"): cell}
    lines = beyond_table(summary, records, ["wild"]).splitlines()
    assert lines[0].startswith("| Variant | wild SR ↑ | wild SPL ↑")
    paper, near = lines[2], lines[3]
    assert paper.startswith("| TARIC, the paper's method |") and "| 50 % | 10.0 % |" in paper
    assert near.startswith("| the paper's + latency-proof near-field map |") and "| 0 % | 100.0 % |" in near
    assert len([line for line in lines if line.startswith("| ")]) == 3  # header and the two rows present


def test_paired_table_puts_two_settings_side_by_side() -> None:
    from taric.eval.report import paired_table

    def unit(method, success, episode):
        return {
            "scene": "wild",
            "method": method,
            "seed": 0,
            "episode": episode,
            "success": success,
            "oracle_success": success,
            "stop_rule": "self",
            "spl": 0.0,
            "oracle_spl": 0.0,
            "ended_cue_free": True,
            "survival_m": 0.0,
        }

    clean = [unit("taric", True, 0), unit("taric", False, 1)]
    drifted = [unit("taric", False, 0), unit("taric", False, 1)]
    lines = paired_table([("no drift", clean), ("drift", drifted)], ["taric"], ["wild"]).splitlines()
    assert lines[0] == (
        "| Method | wild no drift SR ↑ | wild no drift SR (oracle stop) ↑ | wild drift SR ↑ "
        "| wild drift SR (oracle stop) ↑ |"
    )
    assert lines[2] == "| TARIC (ours) | 50.0 | 50.0 | 0.0 | 0.0 |"
