"""``taric report DIR``: the paper's tables and figures from a benchmark run folder.

Writes into ``DIR/report`` (or ``out_dir``):

* ``table_main.md`` / ``.tex``: laid out like the paper's Table I, one row per method (ablations
  apart), per scene SR, SR (oracle stop), SPL, Fail@CF and CFSR@10/25/50 as mean +- std over seeds;
* ``table_ablation.md`` / ``.tex``: the ablation table (w/o Cue Extraction, w/o 3D Cue Memory,
  w/o Trav. Grounding, Full system; SR, SPL, Fail@CF, CFSR@50), per scene;
* ``table_task.md``: per scene and platform, the episodes reported, how many start cue-available
  (the goal in the start view by ground truth, ``taric.sim.episodes``), the simulated perception's
  profile and fingerprint (or the VLM) and the scene generator version; also printed;
* ``table_iou.md`` / ``.tex``: traversability IoU per perception backend (``taric.eval.iou``; the
  simulated one at the run's profile) on the run's platform, with the median call latency;
* ``table_iou_platforms.md`` / ``.tex``: the same backends' IoU on each platform (its own views at
  its own tau_trav) and on both pooled: the paper's Table II names the Wild scene but not the
  platform, and the profiles are calibrated to it on both pooled (``taric.sim.perception``);
* ``table_diagnostics.md``: why units end as they do, pooled over seeds and episodes per (scene,
  method): the share of each termination, the median net progress towards the goal
  (``net_progress``), and the goal-mode guidance steps against those with the goal visible in
  the ground truth (many more goal-mode steps than visible ones: the gate passed on distractors);
* ``summary.json``: every number of the tables, machine-readable;
* ``cfsr_vs_distance.png``: CFSR@D against D (0-100 m) per method and scene;
* ``trajectories-<scene>-e<i>-s<seed>.png``: every method on one episode, blue where the goal was
  visible (cue-available), red where not (cue-free), a cross where it failed;
* ``platform-<scene>-e<i>-s<seed>.png``: that episode driven by TARIC as the legged Go1 (tau 0.5)
  and as the wheeled Scout Mini (tau 0.7) on one map, with the share of each path on grass.

Decisions (the paper does not state them):

* Per (method, scene, seed): SR = share of successes, the paper's success (the method stopped
  within 3 m of the goal and sees it, ``taric.sim.episode``); SR (oracle stop) = share of units
  that came within 3 m of the goal with it visible at some moment, what an oracle stop would have
  made a success (a run from before self-stop has only that: its SR is its oracle-stop SR);
  SPL = mean per-episode SPL (and the oracle stop's, in ``summary.json``); Fail@CF and CFSR@D
  over that seed's failed episodes (``taric.eval.metrics``; failed by the paper's success). Then
  mean +- sample std over seeds (``metrics.mean_std``); a seed without failures leaves Fail@CF
  and CFSR out of that mean. SR, Fail@CF and CFSR are printed in percent with one decimal, SPL
  unitless with two, as the paper.
* Only seeds with every episode of the work list done are aggregated: a half-finished run reports
  what is complete, and says how many units are missing.
* Trajectories are read from the run folder when it saved them, otherwise re-simulated
  (``runner.simulate_unit``, bit-identical to the benchmark's run). The platform figure needs
  re-simulation (it drives episodes the run did not), so it is skipped for a VLM run.
* Numbers here come from our simulator; the tables say so in their caption and never carry the
  paper's numbers.
* The references (``taric.policies.REFERENCES``: ``oracle-route`` and ``taric-oracle-exploration``)
  use the ground truth. They come last in every table and figure legend, after TARIC, labelled
  "(reference)", with a note that says what they are (in LaTeX after a rule of their own):
  the oracle route is the ceiling of the simulated world, and TARIC with oracle exploration beside
  TARIC tells how much of TARIC's gap its exploration cue accounts for.
"""

from __future__ import annotations

import json
import math
import textwrap
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from taric.eval import metrics
from taric.eval.results import gate_precision, oracle_spl, oracle_success, stop_rule
from taric.eval.runner import (
    BenchmarkConfig,
    config_from_run,
    load_trajectory,
    read_results,
    read_run,
    run_episode_set,
    simulate_unit,
)
from taric.sim.episode import TERMINATIONS as EPISODE_TERMINATIONS

if TYPE_CHECKING:
    from taric.perception.base import Perception

__all__ = [
    "ABLATIONS",
    "MAIN_METRICS",
    "TERMINATIONS",
    "ReportOutput",
    "ablation_table",
    "aggregate",
    "beyond_table",
    "cfsr_curve",
    "diagnostics",
    "diagnostics_table",
    "format_cell",
    "main_table",
    "net_progress",
    "paired_table",
    "plot_cfsr_vs_distance",
    "plot_platforms",
    "plot_trajectories",
    "task_summary",
    "task_table",
    "write_report",
]

MAIN_METRICS = ("sr", "sr_oracle", "spl", "fail_at_cf", "cfsr@10", "cfsr@25", "cfsr@50")
"""Columns of Table I per scene: SR is the paper's (the method stops within 3 m of the visible goal),
``sr_oracle`` the oracle-stop SR of the same trajectories (it came within 3 m of the visible goal)."""
_HEADERS = {
    "sr": "SR ↑",
    "sr_oracle": "SR (oracle stop) ↑",
    "spl_oracle": "SPL (oracle stop) ↑",
    "spl": "SPL ↑",
    "fail_at_cf": "Fail@CF ↓",
    "cfsr@10": "CFSR@10 ↑",
    "cfsr@25": "CFSR@25 ↑",
    "cfsr@50": "CFSR@50 ↑",
}
_PERCENT = {"sr", "sr_oracle", "fail_at_cf", "cfsr@10", "cfsr@25", "cfsr@50"}
ABLATIONS = (
    ("taric-no-cue-extraction", "w/o Cue Extraction"),
    ("taric-2d-memory", "w/o 3D Cue Memory"),
    ("taric-no-grounding", "w/o Trav. Grounding"),
    ("taric", "Full system"),
)
"""Rows of the ablation table: (method, the paper's row name)."""
_ABLATION_METRICS = ("sr", "sr_oracle", "spl", "fail_at_cf", "cfsr@50")
_ADDITION_LABELS = (
    ("floor", "gate evidence floor"),
    ("consistency", "gate temporal consistency"),
    ("near-field", "latency-proof near-field map"),
    ("progress", "instruction progress"),
    ("drift-aware", "drift-aware memory"),
    ("all", "all additions"),
)
BEYOND = (
    ("taric-paper", "TARIC, the paper's method"),
    *((f"taric-paper+{name}", f"the paper's + {label}") for name, label in _ADDITION_LABELS),
    ("taric-no-additions", "ours, every addition off"),
    ("taric", "TARIC (ours: robust memory)"),
    *((f"taric+{name}", f"ours + {label}") for name, label in _ADDITION_LABELS),
)
"""Rows of the "beyond the paper" table: the paper's method, each addition alone on top of it and
all together, then ours without any addition and the same on top of ``taric``
(``taric.config.ADDITIONS``, ``taric.policies.VARIANTS``)."""
_BEYOND_METRICS = ("sr", "spl", "fail_at_cf", "cfsr@50")
_VARIANT_ROWS = {name for name, _ in BEYOND} - {"taric", "taric-paper"}
_ABLATED = {name for name, _ in ABLATIONS[:-1]} | _VARIANT_ROWS
_CAPTION = "Our simulator, not the paper's numbers."


# -- aggregation ----------------------------------------------------------------------------------


def _seed_metrics(records: Sequence[dict], distances_m: Iterable[float]) -> dict[str, float]:
    """SR, SPL, Fail@CF, CFSR@D of one (method, scene, seed)."""
    failed = [r for r in records if not r["success"]]
    out = {
        "sr": float(np.mean([bool(r["success"]) for r in records])),
        "sr_oracle": float(np.mean([oracle_success(r) for r in records])),
        "spl": float(np.mean([float(r["spl"]) for r in records])),
        "spl_oracle": float(np.mean([oracle_spl(r) for r in records])),
        "fail_at_cf": metrics.fail_at_cf(np.array([bool(r["ended_cue_free"]) for r in failed], dtype=bool)),
    }
    survival = np.array([float(r["survival_m"]) for r in failed], dtype=np.float64)
    for d in distances_m:
        out[f"cfsr@{d:g}"] = metrics.cfsr(survival, float(d))
    return out


def aggregate(
    records: Iterable[dict],
    *,
    n_episodes: int | None = None,
    distances_m: Sequence[float] = metrics.CFSR_DISTANCES_M,
) -> dict[tuple[str, str], dict]:
    """``{(scene, method): {metric: (mean, std), "seeds": n, "episodes": n, "missing": n,
    "stop_rule": the records' stop rules joined by "/"}}``.

    ``n_episodes``: episodes a seed must have to count (None: whatever it has); a seed with fewer
    is left out and its missing units are counted.
    """
    groups: dict[tuple[str, str, int], list[dict]] = defaultdict(list)
    for record in records:
        groups[(record["scene"], record["method"], record["seed"])].append(record)
    per_seed: dict[tuple[str, str], list[dict]] = defaultdict(list)
    missing: dict[tuple[str, str], int] = defaultdict(int)
    sizes: dict[tuple[str, str], int] = {}
    rules: dict[tuple[str, str], set[str]] = defaultdict(set)
    for (scene, method, _seed), group in sorted(groups.items()):
        rules[(scene, method)].update(stop_rule(r) for r in group)
        if n_episodes is not None and len(group) < n_episodes:
            missing[(scene, method)] += n_episodes - len(group)
            continue
        per_seed[(scene, method)].append(_seed_metrics(group, distances_m))
        sizes[(scene, method)] = len(group)
    out: dict[tuple[str, str], dict] = {}
    for key in sorted(set(per_seed) | set(missing)):
        seeds = per_seed.get(key, [])
        row: dict = {
            "seeds": len(seeds),
            "episodes": sizes.get(key, 0),
            "missing": missing.get(key, 0),
            "stop_rule": "/".join(sorted(rules[key])),
        }
        names = seeds[0].keys() if seeds else ()
        for name in names:
            row[name] = metrics.mean_std([s[name] for s in seeds])
        out[key] = row
    return out


def cfsr_curve(
    records: Iterable[dict], distances_m: Sequence[float] | NDArray[np.float64]
) -> dict[tuple[str, str], np.ndarray]:
    """``{(scene, method): CFSR@D}`` for each D (mean over seeds; NaN where no seed has a failure)."""
    groups: dict[tuple[str, str], dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        if not r["success"]:
            groups[(r["scene"], r["method"])][r["seed"]].append(float(r["survival_m"]))
    curves = {}
    for key, by_seed in groups.items():
        values = np.array(
            [[metrics.cfsr(np.array(s), float(d)) for d in distances_m] for s in by_seed.values()]
        )
        curves[key] = np.nanmean(values, axis=0)
    return curves


def format_cell(name: str, value: tuple[float, float] | None, *, latex: bool = False) -> str:
    """``41.0 ± 4.0`` (percent) or ``0.35 ± 0.03`` (SPL); ``-`` when undefined, no ``±`` for one seed."""
    if value is None or math.isnan(value[0]):
        return "--" if latex else "-"
    mean, std = value
    scale, digits = (100.0, 1) if name in _PERCENT else (1.0, 2)
    text = f"{scale * mean:.{digits}f}"
    if not math.isnan(std):
        text += (r"$\pm$" if latex else " ± ") + f"{scale * std:.{digits}f}"
    return text


_REFERENCE_LABELS = {
    "oracle-route": "Oracle route (reference)",
    "taric-oracle-exploration": "TARIC + oracle exploration (reference)",
}
_REFERENCE_NOTE = (
    "References (listed last) use the ground truth: the oracle route follows the true fastest route "
    "under every method's timing (the ceiling of the simulated world); TARIC + oracle exploration "
    "is TARIC with the true route direction as its exploration bearing."
)


def _references() -> tuple[str, ...]:
    try:
        from taric.policies import REFERENCES
    except ImportError:
        return tuple(_REFERENCE_LABELS)
    return tuple(REFERENCES)


def _display(method: str) -> str:
    names = {"taric": "TARIC (ours)", "taric-paper": "TARIC, paper bootstrap (ours)", **_REFERENCE_LABELS}
    return names.get(method, f"{method} (reference)" if method in _references() else method)


def _order(methods: Iterable[str]) -> list[str]:
    """Baselines first (registry order), then the TARIC family, as the paper's table; then the
    references (ground truth)."""
    methods = list(dict.fromkeys(methods))
    try:
        from taric.policies import METHODS

        known = list(METHODS)
    except ImportError:
        known = []
    rank = {m: i for i, m in enumerate(known)}
    references = _references()

    def key(method: str) -> tuple:
        if method in references:
            group = 3
        else:
            group = 2 if method == "taric" else 1 if method.startswith("taric") else 0
        return group, rank.get(method, len(rank)), method

    return sorted(methods, key=key)


def main_table(summary: Mapping[tuple[str, str], dict], scenes: Sequence[str]) -> tuple[str, str]:
    """(Markdown, LaTeX) of Table I: methods x (scene x ``MAIN_METRICS``)."""
    methods = _order(m for (s, m) in summary if s in scenes and m not in _ABLATED)
    return _table(summary, scenes, [(m, _display(m)) for m in methods], MAIN_METRICS, "Method")


def ablation_table(summary: Mapping[tuple[str, str], dict], scenes: Sequence[str]) -> tuple[str, str]:
    """(Markdown, LaTeX) of the ablation table, rows present in the run only."""
    rows = [(m, label) for m, label in ABLATIONS if any((s, m) in summary for s in scenes)]
    return _table(summary, scenes, rows, _ABLATION_METRICS, "Variant")


def beyond_table(
    summary: Mapping[tuple[str, str], dict], records: Sequence[dict], scenes: Sequence[str]
) -> str:
    """Markdown of the "beyond the paper" table (``BEYOND`` rows present in the run): per scene SR,
    SPL, Fail@CF, CFSR@50 (mean over seeds), the share of units ended by takeover and the gate's
    precision (goal-mode guidance steps with the goal in view / goal-mode steps, pooled;
    ``taric.eval.results.gate_precision``)."""
    rows = [(m, label) for m, label in BEYOND if any((s, m) in summary for s in scenes)]
    header = "| Variant | " + " | ".join(
        f"{s} {name}"
        for s in scenes
        for name in (*(_HEADERS[c] for c in _BEYOND_METRICS), "takeover", "gate precision")
    )
    lines = [header + " |", "|---|" + "---|" * (len(scenes) * (len(_BEYOND_METRICS) + 2))]
    for method, label in rows:
        cells = []
        for scene in scenes:
            cells += [format_cell(c, summary.get((scene, method), {}).get(c)) for c in _BEYOND_METRICS]
            group = [r for r in records if r["scene"] == scene and r["method"] == method]
            takeover = sum(r["termination"] == "takeover" for r in group) / len(group) if group else math.nan
            precision = gate_precision(group) if group else None
            cells.append("—" if not group else f"{100.0 * takeover:.0f} %")
            cells.append("—" if precision is None else f"{100.0 * precision:.1f} %")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    note = (
        "\nSR, Fail@CF, CFSR in %, SPL unitless, as in the main table; takeover: units ended by a "
        "takeover; gate precision: goal-mode guidance steps with the goal in view in the ground truth "
        f"over goal-mode steps, pooled over the units. {_CAPTION}\n"
    )
    return "\n".join(lines) + "\n" + note


def paired_table(
    settings: Sequence[tuple[str, Sequence[dict]]],
    methods: Sequence[str],
    scenes: Sequence[str],
    labels: Mapping[str, str] | None = None,
) -> str:
    """Markdown of SR and SR (oracle stop) per scene for ``methods`` under each of two or more
    ``settings`` ((label, records) pairs, e.g. without and with odometry drift): one row per method
    (named by ``labels`` where given), the settings side by side within each scene (mean over
    seeds, as the main table)."""
    summaries = [(label, aggregate(records)) for label, records in settings]
    columns = [
        (scene, label, metric) for scene in scenes for label, _ in summaries for metric in ("sr", "sr_oracle")
    ]
    header = "| Method | " + " | ".join(
        f"{scene} {label} {_HEADERS[metric]}" for scene, label, metric in columns
    )
    lines = [header + " |", "|---|" + "---|" * len(columns)]
    by_label = dict(summaries)
    for method in methods:
        cells = [
            format_cell(metric, by_label[label].get((scene, method), {}).get(metric))
            for scene, label, metric in columns
        ]
        label = (labels or {}).get(method, _display(method))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + f"\n\nSR in %. {_CAPTION}\n"


def _table(summary, scenes, rows, columns, first) -> tuple[str, str]:
    references = [m for m, _ in rows if m in _references()]
    header = f"| {first} | " + " | ".join(f"{s} {_HEADERS[c]}" for s in scenes for c in columns) + " |"
    lines = [header, "|---|" + "---|" * (len(scenes) * len(columns))]
    for method, label in rows:
        cells = [format_cell(c, summary.get((s, method), {}).get(c)) for s in scenes for c in columns]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    seeds = sorted({summary[k]["seeds"] for k in summary if k[0] in scenes})
    episodes = sorted({summary[k]["episodes"] for k in summary if k[0] in scenes})
    spread = "one seed (no std)" if seeds == [1] else f"mean ± std over {'/'.join(map(str, seeds))} seeds"
    stops = {summary[k].get("stop_rule", "oracle") for k in summary if k[0] in scenes}
    note = (
        f"\n{spread} of {'/'.join(map(str, episodes))} episodes "
        f"per scene; SR, Fail@CF, CFSR in %, SPL unitless. {_stop_note(stops)} {_CAPTION}"
        + (f" {_REFERENCE_NOTE}" if references else "")
        + "\n"
    )
    markdown = "\n".join(lines) + "\n" + note
    latex_head = [
        r"\begin{tabular}{l" + "c" * (len(scenes) * len(columns)) + "}",
        r"\toprule",
        f"\\multirow{{2}}{{*}}{{{first}}} & "
        + " & ".join(rf"\multicolumn{{{len(columns)}}}{{c}}{{{s.capitalize()}}}" for s in scenes)
        + r" \\",
        " & " + " & ".join(_latex_header(c) for _ in scenes for c in columns) + r" \\",
        r"\midrule",
    ]
    body = []
    for m, label in rows:
        if references and m == references[0]:
            body.append(r"\midrule")  # the references' own group
        latex_cells = (
            format_cell(c, summary.get((s, m), {}).get(c), latex=True) for s in scenes for c in columns
        )
        body.append(_latex(label) + " & " + " & ".join(latex_cells) + r" \\")
    comments = [f"% {_CAPTION}"] + ([f"% {_REFERENCE_NOTE}"] if references else [])
    latex = "\n".join([*comments, *latex_head, *body, r"\bottomrule", r"\end{tabular}"]) + "\n"
    return markdown, latex


def _stop_note(rules: set[str]) -> str:
    """What the SR column counts, by the stop rules of the records (``taric.sim.episode``)."""
    if rules <= {"self"}:
        return (
            "SR: the method stopped itself within 3 m of the goal, seeing it; SR (oracle stop): the "
            "same trajectories stopped the first time they came within 3 m of the visible goal."
        )
    if rules <= {"oracle"}:
        return (
            "Run under the oracle stop (an oracle ended each episode the first time the robot came "
            "within 3 m of the visible goal): SR is the oracle-stop SR."
        )
    return "Stop rules differ between rows (self-stop and oracle stop): compare the SR (oracle stop) column."


def _latex_header(column: str) -> str:
    return _HEADERS[column].replace("↑", r"$\uparrow$").replace("↓", r"$\downarrow$")


def _latex(text: str) -> str:
    return text.replace("_", r"\_").replace("&", r"\&").replace("%", r"\%")


# -- diagnostics ----------------------------------------------------------------------------------

TERMINATIONS = EPISODE_TERMINATIONS
"""How a unit ends (``taric.sim.episode.TERMINATIONS``), in the diagnostics' column order."""


def net_progress(start_distance_m: float, final_distance_m: float) -> float:
    """Share of the straight-line start distance to the goal closed at the end: 1 at the goal, 0 where
    it started from, negative when the robot ended farther away than it started."""
    if not (math.isfinite(start_distance_m) and start_distance_m > 0.0):
        raise ValueError(f"start_distance_m must be finite and > 0, actual value: {start_distance_m!r}")
    return 1.0 - float(final_distance_m) / float(start_distance_m)


def diagnostics(records: Iterable[dict], start_distance_m: Mapping[tuple[str, str, int], float]) -> dict:
    """``{(scene, method): {"units", <termination share>..., "median_progress", "goal_steps",
    "visible_steps"}}`` pooled over seeds and episodes; ``start_distance_m[(scene, platform,
    episode)]`` is the straight-line start-to-goal distance of each episode. Raises ValueError for
    a termination not in ``TERMINATIONS``."""
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for record in records:
        if record["termination"] not in TERMINATIONS:
            raise ValueError(
                f"unknown termination {record['termination']!r} (expected one of {TERMINATIONS})"
            )
        groups[(record["scene"], record["method"])].append(record)
    out = {}
    for key, group in sorted(groups.items()):
        row: dict = {"units": len(group)}
        for name in TERMINATIONS:
            row[name] = sum(r["termination"] == name for r in group) / len(group)
        progress = [  # a non-finite final distance is written as null: no progress to report
            net_progress(start_distance_m[(r["scene"], r["platform"], r["episode"])], r["final_distance_m"])
            for r in group
            if r["final_distance_m"] is not None
        ]
        row["median_progress"] = float(np.median(progress)) if progress else math.nan
        row["goal_steps"] = int(sum(r["mode_steps"].get("goal", 0) for r in group))
        row["visible_steps"] = int(sum(r["visible_steps"] for r in group))
        out[key] = row
    return out


def diagnostics_table(rows: Mapping[tuple[str, str], dict], scenes: Sequence[str]) -> str:
    """Markdown of ``diagnostics``: one row per (scene, method)."""
    lines = [
        "| Scene | Method | units | success | false stop | takeover | stuck | timeout | median net progress "
        "| goal-mode steps | goal-visible steps |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for scene in scenes:
        for method in _order(m for (s, m) in rows if s == scene):
            row = rows[(scene, method)]
            shares = " | ".join(f"{100.0 * row[name]:.0f} %" for name in TERMINATIONS)
            lines.append(
                f"| {scene} | {_display(method)} | {row['units']} | {shares} | {row['median_progress']:+.2f} "
                f"| {row['goal_steps']} | {row['visible_steps']} |"
            )
    note = (
        "\nPooled over seeds and episodes. Net progress: 1 - final / start straight-line distance to the "
        "goal (1 at the goal, < 0 farther than the start). Goal-mode steps: guidance steps driven by a "
        "goal cue that passed the gate; goal-visible: steps with the goal in view in the ground truth. "
        f"{_CAPTION}" + (f" {_REFERENCE_NOTE}" if any(m in _references() for _, m in rows) else "") + "\n"
    )
    return "\n".join(lines) + "\n" + note


# -- figures --------------------------------------------------------------------------------------


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_cfsr_vs_distance(records: Sequence[dict], path: str | Path, max_distance_m: float = 100.0) -> Path:
    """CFSR@D against D for every method, one panel per scene."""
    plt = _pyplot()
    distances = np.linspace(0.0, max_distance_m, 101)
    curves = cfsr_curve(records, distances)
    scenes = sorted({s for s, _ in curves}) or ["-"]
    figure, axes = plt.subplots(1, len(scenes), figsize=(5.5 * len(scenes), 4), squeeze=False, dpi=110)
    for ax, scene in zip(axes[0], scenes, strict=True):
        for method in _order(m for s, m in curves if s == scene):
            style = ":" if method in _references() else "-" if method.startswith("taric") else "--"
            ax.plot(distances, 100.0 * curves[(scene, method)], style, label=_display(method))
        for d in metrics.CFSR_DISTANCES_M:
            ax.axvline(d, color="grey", linewidth=0.5)
        ax.set_title(f"{scene}: cue-free survival of failed episodes")
        ax.set_xlabel("D (m)")
        ax.set_ylabel("CFSR@D (%)")
        ax.set_ylim(0, 100)
        ax.legend(fontsize=7)
    figure.tight_layout()
    return _save(figure, path)


def _save(figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    _pyplot().close(figure)
    return path


@dataclass(frozen=True)
class _Track:
    label: str
    xy_m: np.ndarray
    visible: np.ndarray
    success: bool


def _draw_map(ax, world, tracks: Sequence[_Track], goal_xy, *, colours=None, margin_m: float = 60.0) -> None:
    """The terrain map with tracks: cue-available blue, cue-free red (or one colour per track)."""
    from matplotlib.collections import LineCollection

    from taric.viz.episode_plot import terrain_image

    x0, y0 = world.origin_m
    extent = (x0, x0 + world.size_m[0], y0, y0 + world.size_m[1])
    ax.imshow(terrain_image(world), origin="lower", extent=extent, interpolation="nearest")
    points = [np.asarray(goal_xy, dtype=float)[None, :2]]
    for i, track in enumerate(tracks):
        xy = track.xy_m.reshape(-1, 2)
        points.append(xy)
        if len(xy) > 1:
            segments = np.stack([xy[:-1], xy[1:]], axis=1)
            if colours is None:
                colour = np.where(track.visible[:-1, None], [[0.1, 0.3, 1.0, 1.0]], [[0.9, 0.1, 0.1, 1.0]])
            else:
                colour = colours[i]
            # matplotlib's stubs ask for a Sequence of segments; its (N, 2, 2) array form works the same
            ax.add_collection(
                LineCollection(segments, colors=colour, linewidths=2.0, label=track.label)  # type: ignore[arg-type]
            )
        ax.plot(*xy[0], "o", color="white", markeredgecolor="black", markersize=8)
        if not track.success:
            ax.plot(*xy[-1], "x", color="black", markersize=12, markeredgewidth=3)
    ax.plot(*np.asarray(goal_xy)[:2], "*", color="gold", markeredgecolor="black", markersize=16)
    everything = np.vstack(points)
    low, high = everything.min(axis=0) - margin_m, everything.max(axis=0) + margin_m
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")


def _track(config: BenchmarkConfig, run_dir: Path | None, method: str, episode, seed: int) -> _Track:
    saved = None
    if run_dir is not None:
        saved = load_trajectory(run_dir, method, episode.scene, seed, episode.index)
    if saved is not None:
        assert run_dir is not None  # saved was read from it
        xy, visible = saved["xy_m"], saved["visible"].astype(bool)
        key = (method, episode.scene, episode.index, seed)
        records = [
            r for r in read_results(run_dir) if (r["method"], r["scene"], r["episode"], r["seed"]) == key
        ]
        success = bool(records[0]["success"]) if records else False
    else:
        result = simulate_unit(config, method, episode, seed)
        xy, visible, success = result.positions.reshape(-1, 2), result.visible.astype(bool), result.success
    return _Track(label=_display(method), xy_m=xy, visible=visible, success=success)


def _world(config: BenchmarkConfig, scene: str):
    from taric.eval.runner import _CACHE

    return _CACHE.world(config.scene, scene)


def _goal(config: BenchmarkConfig, episode) -> np.ndarray:
    return np.asarray(_world(config, episode.scene).objects[episode.goal_index].position_m[:2])


def plot_trajectories(
    config: BenchmarkConfig,
    episode,
    seed: int,
    path: str | Path,
    *,
    methods: Sequence[str] | None = None,
    run_dir: str | Path | None = None,
) -> Path:
    """Every method's trajectory on ``episode`` (run ``seed``), one panel each."""
    plt = _pyplot()
    methods = _order(methods or config.methods)
    world = _world(config, episode.scene)
    goal = _goal(config, episode)
    run = None if run_dir is None else Path(run_dir)
    tracks = [_track(config, run, m, episode, seed) for m in methods]
    n = len(tracks)
    cols = min(n, 5)
    rows = math.ceil(n / cols)
    figure, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.6 * rows + 0.6), squeeze=False, dpi=110)
    for ax, track in zip(axes.ravel(), tracks, strict=False):
        _draw_map(ax, world, [track], goal)
        outcome = "success" if track.success else "failure"
        ax.set_title(f"{track.label}\n{outcome}, {_length(track.xy_m):.0f} m", fontsize=8)
        ax.tick_params(labelsize=6)
    for ax in axes.ravel()[n:]:
        ax.set_axis_off()
    heading = (
        f"{episode.scene} episode {episode.index}, seed {seed} ({episode.platform}): {episode.instruction}"
    )
    figure.suptitle(
        textwrap.fill(heading, 40 * cols) + "\nblue: cue-available, red: cue-free, x: failure", fontsize=8
    )
    figure.tight_layout()
    return _save(figure, path)


def _length(xy: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) if len(xy) > 1 else 0.0


def grass_share(world, xy_m: np.ndarray) -> float:
    """Share of the path length driven on grass (by the terrain at each segment's midpoint)."""
    from taric.sim.world import Terrain

    xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
    if len(xy) < 2:
        return 0.0
    lengths = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    on_grass = world.terrain_at((xy[:-1] + xy[1:]) / 2.0) == Terrain.GRASS
    total = lengths.sum()
    return float(lengths[on_grass].sum() / total) if total > 0 else 0.0


def plot_platforms(
    config: BenchmarkConfig, episode, seed: int, path: str | Path, *, method: str = "taric"
) -> tuple[Path, dict[str, float]]:
    """The paper's platform figure: ``episode`` driven as Go1 (tau 0.5) and as Scout Mini (tau 0.7).

    The episode's start, goal and instruction are kept; its platform (and so the policy's tau_trav
    and the shortest path) is set per robot. Returns the figure and each platform's grass share.
    """
    from taric.sim.routes import shortest_path_length_m

    plt = _pyplot()
    world = _world(config, episode.scene)
    goal = _goal(config, episode)
    tracks, shares = [], {}
    for platform, tau in (("go1", 0.5), ("scout_mini", 0.7)):
        shortest = shortest_path_length_m(world, episode.start_xy_yaw[:2], goal, platform)
        driven = replace(episode, platform=platform, shortest_path_m=shortest or episode.shortest_path_m)
        result = simulate_unit(config, method, driven, seed)
        xy = result.positions.reshape(-1, 2)
        shares[platform] = grass_share(world, xy)
        label = f"{platform} (tau {tau}): {result.termination}, {100 * shares[platform]:.0f} % on grass"
        tracks.append(_Track(label=label, xy_m=xy, visible=result.visible, success=result.success))
    figure, ax = plt.subplots(figsize=(7, 7), dpi=110)
    _draw_map(ax, world, tracks, goal, colours=[(1.0, 0.55, 0.0, 1.0), (0.1, 0.3, 1.0, 1.0)])
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(
        f"{episode.scene} episode {episode.index}, seed {seed}, {_display(method)}: legged vs wheeled",
        fontsize=9,
    )
    figure.tight_layout()
    return _save(figure, path), shares


# -- the report -----------------------------------------------------------------------------------


@dataclass
class ReportOutput:
    out_dir: Path
    files: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    summary: dict = field(default_factory=dict)

    def text(self) -> str:
        lines = [f"report in {self.out_dir}:"] + [f"  {p.name}" for p in self.files] + self.notes
        return "\n".join(lines)


def write_report(
    run_dir: str | Path,
    out_dir: str | Path | None = None,
    *,
    episode: tuple[str, int] | None = None,
    seed: int | None = None,
    figures: bool = True,
    iou_views: int = 12,
    iou_backends: Mapping[str, Perception] | None = None,
    scene_cache_dir: str | Path | None = None,
    seeds: Sequence[int] | None = None,
) -> ReportOutput:
    """Write the tables and figures of ``run_dir`` (see the module docstring).

    ``seeds``: report only the units of these run seeds (tables, diagnostics, CFSR curve), e.g. the
    complete seeds of a run still under way, whose diagnostics would otherwise pool the incomplete
    ones too; None: every unit (the tables keep only complete seeds either way).
    """
    run_dir = Path(run_dir)
    config = config_from_run(run_dir, scene_cache_dir=scene_cache_dir)
    records = read_results(run_dir)
    if seeds is not None:
        present = sorted({r["seed"] for r in records})
        unknown = sorted(set(seeds) - set(present))
        if not seeds or unknown:
            raise ValueError(f"seeds must be some of the run's seeds {present}, actual value: {list(seeds)}")
        wanted = set(seeds)
        records = [r for r in records if r["seed"] in wanted]
    out = ReportOutput(Path(out_dir) if out_dir is not None else run_dir / "report")
    out.out_dir.mkdir(parents=True, exist_ok=True)
    scenes = [s for s in config.scenes if any(r["scene"] == s for r in records)] or list(config.scenes)
    summary = aggregate(records, n_episodes=config.n_episodes)
    missing = sum(row["missing"] for row in summary.values())
    if missing:
        out.notes.append(f"{missing} units of incomplete seeds are left out of the tables")
    for name, (markdown, latex) in (
        ("table_main", main_table(summary, scenes)),
        ("table_ablation", ablation_table(summary, scenes)),
    ):
        out.files += [
            _write(out.out_dir / f"{name}.md", markdown),
            _write(out.out_dir / f"{name}.tex", latex),
        ]
    out.summary = {
        f"{scene}/{method}": {k: (list(v) if isinstance(v, tuple) else v) for k, v in row.items()}
        for (scene, method), row in summary.items()
    }
    if any(m in _VARIANT_ROWS for _, m in summary):
        out.files.append(_write(out.out_dir / "table_beyond.md", beyond_table(summary, records, scenes)))
    task = task_summary(config, run_dir, records)
    out.files.append(_write(out.out_dir / "table_task.md", task_table(task)))
    out.summary["task"] = task
    out.notes += [
        f"{key}: {row['n_episodes']} episodes, {100.0 * row['cue_available_share']:.0f} % cue-available "
        f"starts; perception {row['perception']}"
        for key, row in task.items()
    ]
    starts = _start_distances(config, run_dir, records)
    diagnosis = diagnostics(records, starts)
    out.files.append(_write(out.out_dir / "table_diagnostics.md", diagnostics_table(diagnosis, scenes)))
    out.summary["diagnostics"] = {f"{scene}/{method}": row for (scene, method), row in diagnosis.items()}
    if iou_views > 0:
        out.summary["iou"] = _iou(config, scenes, iou_views, iou_backends or {}, out)
    if figures:
        out.files.append(plot_cfsr_vs_distance(records, out.out_dir / "cfsr_vs_distance.png"))
        _episode_figures(config, run_dir, records, episode, seed, out)
    out.files.append(
        _write(out.out_dir / "summary.json", json.dumps(_no_nan(out.summary), indent=1, sort_keys=True))
    )
    return out


def task_summary(config: BenchmarkConfig, run_dir: Path, records: Sequence[dict]) -> dict:
    """{"scene/platform": the episode set's summary (``EpisodeSet.summary``: its mix of cue-available
    and cue-free starts, goals, shortest paths), with the perception (profile and fingerprint, or the
    VLM) and the scene generator version of the run} for the scenes and platforms of ``records``."""
    from taric.sim.perception import SimPerceptionConfig

    identity = read_run(run_dir)["identity"]
    perception = config.perception
    if perception.kind == "sim":
        name = f"{perception.profile} ({SimPerceptionConfig.profile(perception.profile).fingerprint()})"
    else:
        name = f"{dict(perception.options).get('vlm')}: {dict(perception.options).get('model')}"
    out = {}
    for scene, platform in sorted({(r["scene"], r["platform"]) for r in records}):
        episodes = run_episode_set(run_dir, scene, platform).head(config.n_episodes)
        available = sum(e.cue_available_start for e in episodes)
        out[f"{scene}/{platform}"] = {
            "n_episodes": len(episodes),
            "cue_available_starts": int(available),
            "cue_available_share": round(available / len(episodes), 4) if episodes else 0.0,
            "perception": name,
            "generator_version": identity["scene"].get("generator_version"),
        }
    return out


def task_table(task: Mapping[str, dict]) -> str:
    """Markdown table of ``task_summary``."""
    lines = [
        "| scene / platform | episodes | cue-available starts | perception | scene generator |",
        "|---|---|---|---|---|",
    ]
    for key, row in task.items():
        lines.append(
            f"| {key} | {row['n_episodes']} | {row['cue_available_starts']} "
            f"({100.0 * row['cue_available_share']:.0f} %) | {row['perception']} "
            f"| v{row['generator_version']} |"
        )
    return "\n".join(lines) + "\n"


def _start_distances(config: BenchmarkConfig, run_dir: Path, records: Sequence[dict]) -> dict:
    """{(scene, platform, episode): straight-line start-to-goal distance} of the episodes in ``records``."""
    out = {}
    for scene, platform in sorted({(r["scene"], r["platform"]) for r in records}):
        for episode in run_episode_set(run_dir, scene, platform).episodes:
            start = np.asarray(episode.start_xy_yaw[:2], dtype=np.float64)
            out[(scene, platform, episode.index)] = float(np.linalg.norm(_goal(config, episode) - start))
    return out


def _episode_figures(config, run_dir, records, episode, seed, out: ReportOutput) -> None:
    scene, index = episode if episode is not None else (config.scenes[0], 0)
    seed = config.seeds[0] if seed is None else seed
    episode_set = run_episode_set(run_dir, scene, config.platform)
    chosen = [e for e in episode_set.episodes if e.index == index]
    if not chosen:
        raise ValueError(f"{scene} has no episode {index} in {run_dir}")
    methods = sorted({r["method"] for r in records if r["scene"] == scene}) or list(config.methods)
    name = f"{scene}-e{index}-s{seed}"
    can_simulate = config.perception.kind == "sim"
    if can_simulate or config.trajectories:
        out.files.append(
            plot_trajectories(
                config,
                chosen[0],
                seed,
                out.out_dir / f"trajectories-{name}.png",
                methods=methods,
                run_dir=run_dir,
            )
        )
    if can_simulate:
        path, shares = plot_platforms(config, chosen[0], seed, out.out_dir / f"platform-{name}.png")
        out.files.append(path)
        out.summary["platform_grass_share"] = {"episode": name, **shares}
    else:
        out.notes.append("platform figure skipped: a VLM run cannot be re-simulated")


def _iou(
    config: BenchmarkConfig, scenes, n_views: int, extra: Mapping[str, Perception], out: ReportOutput
) -> dict:
    from taric.config import PLATFORM_TAU_TRAV
    from taric.eval.iou import (
        IoUConfig,
        evaluate_backends,
        iou_platform_table,
        iou_table,
        pool,
        sample_views,
    )
    from taric.sim.perception import DEFAULT_PROFILE, SimPerception, SimPerceptionConfig
    from taric.sim.streams import rng_for

    profile = config.perception.profile if config.perception.kind == "sim" else DEFAULT_PROFILE
    e = config.episode
    iou_config = IoUConfig(
        image_width_px=e.image_width_px,
        image_height_px=e.image_height_px,
        hfov_deg=e.hfov_deg,
        camera_height_m=e.camera_height_m,
        max_range_m=e.max_range_m,
    )
    tau = PLATFORM_TAU_TRAV[config.platform]
    platforms = [config.platform] + [p for p in PLATFORM_TAU_TRAV if p != config.platform]
    # {scene: {platform: {backend: result}}}; each platform on its own views, the same seeds
    by_platform: dict[str, dict[str, dict]] = {}
    for scene in scenes:
        world = _world(config, scene)
        by_platform[scene] = {}
        for platform in platforms:
            views = sample_views(world, platform, n_views, rng_for(0, 0, f"iou-{scene}"), iou_config)
            backends: dict[str, Perception] = {
                f"SimPerception ({profile})": SimPerception(
                    world, rng_for(0, 0, "iou-perception"), SimPerceptionConfig.profile(profile)
                ),
                **extra,
            }
            by_platform[scene][platform] = evaluate_backends(
                backends, world, views, tau_trav=PLATFORM_TAU_TRAV[platform], config=iou_config
            )
    results = {scene: by_platform[scene][config.platform] for scene in scenes}
    markdown, latex = iou_table(results)
    note = f"\n{n_views} views per scene, {config.platform} (tau_trav {tau}). {_CAPTION}\n"
    wide_md, wide_tex = iou_platform_table(by_platform, PLATFORM_TAU_TRAV)
    wide_note = (
        f"\n{n_views} views per scene and platform, each platform's IoU at its own tau_trav; 'both "
        f"platforms' pools their pixels. {_CAPTION}\n"
    )
    out.files += [
        _write(out.out_dir / "table_iou.md", markdown + note),
        _write(out.out_dir / "table_iou.tex", latex),
        _write(out.out_dir / "table_iou_platforms.md", wide_md + wide_note),
        _write(out.out_dir / "table_iou_platforms.tex", wide_tex),
    ]

    def numbers(r) -> dict:
        return {"iou": r.iou, "mean_view_iou": r.mean_view_iou, "failures": r.failures}

    out.summary["iou_by_platform"] = {
        scene: {
            **{p: {name: numbers(r) for name, r in rs.items()} for p, rs in by_p.items()},
            "both": {name: numbers(pool([rs[name] for rs in by_p.values()])) for name in results[scene]},
        }
        for scene, by_p in by_platform.items()
    }
    return {scene: {name: numbers(r) for name, r in rs.items()} for scene, rs in results.items()}


def _no_nan(value: object) -> object:
    """NaN (an undefined metric) as JSON null."""
    if isinstance(value, dict):
        return {k: _no_nan(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_no_nan(v) for v in value]
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path
