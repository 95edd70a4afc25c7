"""Can the full benchmark protocol run in 60 minutes here? The frame-time floor against the budget.

    python benchmarks/protocol_floor.py [--run DIR] [--poses 24] [--minutes 60] [--cores 2]

The full protocol is 6000 units (2 scenes x 100 episodes x 3 seeds x 10 methods, 3000 per scene).
Each unit makes one perception update (a rendered frame, ``SimPerception``, then ~3 guidance and ~29
control steps) every 2.8 s of simulated time, and most units run to their time budget. The mean
number of updates per unit of each scene is read from a run folder's ``episodes.jsonl`` (``--run``;
a finished or partial full run), else it is the mean over the 6000 units of our full run
(2026-12-16): Wild 1052, Suburban 558.

The script times, with ``Renderer(threads=1)`` (what each benchmark worker uses) at the paper's
640 x 480 on the episodes' start views of each scene (``sample_episodes(..., seed=0)``; per view the best of
``--repeats`` renders, interleaved):

* the frame as the benchmark renders it (depth and labels, ``rgb=False``);
* **the march alone**: the same kernel with ``_fill`` returning at once, so the column DDA, the
  y-buffer tests and the sky run, and no pixel of a surface is written. The variant is built here
  from the source of ``taric.sim.render`` (an exact text edit, checked to apply once), compiled
  without the cache, and never used elsewhere.

A unit cannot cost less than its frames' march, whatever else is made faster: the protocol's floor
is the sum over scenes of 3000 units x updates per unit x march time, over the cores. When that
exceeds ``--minutes``, the target is out of reach with the paper's frame on these cores.
"""

from __future__ import annotations

import argparse
import inspect
import json
import platform
import statistics
import sys
import time
import types
from pathlib import Path

import numba
import numpy as np

import taric.sim.render as render_module
from taric.geometry import pose_from_xy_yaw
from taric.sim.episode import EpisodeConfig, camera_from_base_pose
from taric.sim.episodes import sample_episodes
from taric.sim.scenes import load_scene

SCENES = ("wild", "suburban")
UNITS_PER_SCENE = 100 * 3 * 10
DEFAULT_UPDATES = {"wild": 1052.0, "suburban": 558.0}
_FILL_BODY = "    label = grid.terrain[cell]\n"


def march_only_module() -> types.ModuleType:
    """``taric.sim.render`` with ``_fill`` returning before it writes anything (not cached)."""
    source = inspect.getsource(render_module)
    if source.count(_FILL_BODY) != 1:
        raise RuntimeError("taric.sim.render._fill changed: update the march-only edit in this script")
    source = source.replace(_FILL_BODY, "    return\n" + _FILL_BODY).replace("cache=True", "cache=False")
    module = types.ModuleType("taric_render_march_only")
    sys.modules[module.__name__] = module  # dataclasses look their module up
    exec(compile(source, "taric_render_march_only", "exec"), module.__dict__)
    return module


def updates_per_unit(run: Path | None) -> tuple[dict[str, float], str]:
    """Mean perception updates per unit of each scene: of the run folder, else of our full run."""
    if run is None:
        return dict(DEFAULT_UPDATES), "our full run, 2026-12-16"
    rows = [json.loads(line) for line in (run / "episodes.jsonl").read_text().splitlines() if line]
    means = {}
    for scene in SCENES:
        counts = [row["perception_updates"] for row in rows if row["scene"] == scene]
        if not counts:
            raise SystemExit(f"{run}/episodes.jsonl holds no {scene} units")
        means[scene] = statistics.fmean(counts)
    return means, f"{len(rows)} units of {run}"


def start_views(scene: str, count: int, config: EpisodeConfig) -> tuple[object, list[np.ndarray]]:
    world = load_scene(scene, 0)
    episodes = sample_episodes(world, "scout_mini", count, seed=0, config=config)
    views = []
    for episode in episodes:
        x, y, yaw = episode.start_xy_yaw
        base = pose_from_xy_yaw(x, y, yaw, z_m=world.ground_at_point(x, y))
        views.append(camera_from_base_pose(base, config.camera_height_m))
    return world, views


def frame_times_ms(renderers, views: list[np.ndarray], repeats: int) -> list[float]:
    """Mean over the views of each renderer's best frame time of ``repeats``, interleaved per view
    (so that a change in the machine's load hits all renderers alike), in ms."""
    for renderer in renderers:
        for view in views:
            renderer.render(view, rgb=False)  # compilation and caches
    best = np.full((len(renderers), len(views)), np.inf)
    for _ in range(repeats):
        for j, view in enumerate(views):
            for i, renderer in enumerate(renderers):
                start = time.perf_counter()
                renderer.render(view, rgb=False)
                best[i, j] = min(best[i, j], time.perf_counter() - start)
    return [1e3 * float(row.mean()) for row in best]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--run", type=Path, help="a benchmark run folder (its episodes.jsonl)")
    parser.add_argument("--poses", type=int, default=24, help="start views per scene")
    parser.add_argument("--repeats", type=int, default=3, help="timed passes over the views (best)")
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--cores", type=int, default=2)
    args = parser.parse_args()
    if args.poses < 1 or args.repeats < 1 or args.cores < 1 or not args.minutes > 0:
        parser.error("--poses, --repeats and --cores must be >= 1 and --minutes > 0")
    updates, source = updates_per_unit(args.run)
    print(f"{platform.processor() or platform.machine()}, numba {numba.__version__}, one thread")
    total_updates = UNITS_PER_SCENE * sum(updates.values())
    budget_ms = 1e3 * args.cores * args.minutes * 60.0 / total_updates
    print(
        f"{2 * UNITS_PER_SCENE} units, perception updates per unit "
        + ", ".join(f"{scene} {updates[scene]:.0f}" for scene in SCENES)
        + f" ({source}): {args.minutes:g} min on {args.cores} cores leave {budget_ms:.2f} ms "
        "per update on average, everything included"
    )
    config = EpisodeConfig()
    camera = config.camera()
    march = march_only_module()
    floor_s = 0.0
    for scene in SCENES:
        world, views = start_views(scene, args.poses, config)
        renderers = (
            render_module.Renderer(world, camera, max_range_m=config.max_range_m, threads=1),
            march.Renderer(world, camera, max_range_m=config.max_range_m, threads=1),
        )
        frame_ms, march_ms = frame_times_ms(renderers, views, args.repeats)
        floor_s += 1e-3 * march_ms * UNITS_PER_SCENE * updates[scene] / args.cores
        print(
            f"{scene} {camera.width}x{camera.height}, {len(views)} start views: labels-only frame "
            f"{frame_ms:.2f} ms, march alone {march_ms:.2f} ms"
        )
    verdict = "over" if floor_s > 60.0 * args.minutes else "within"
    print(
        f"the march alone takes {floor_s / 60.0:.0f} min of the protocol on {args.cores} cores: "
        f"{verdict} the {args.minutes:g} min target"
    )


if __name__ == "__main__":
    main()
