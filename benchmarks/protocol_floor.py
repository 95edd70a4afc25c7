"""Can the full benchmark protocol run in 60 minutes here? The frame-time floor against the budget.

    python benchmarks/protocol_floor.py [--run DIR] [--poses 24] [--minutes 60] [--cores 2]

The full protocol is 8400 units (2 scenes x 100 episodes x 3 seeds x the 14 methods of
``taric.policies.METHODS``, 4200 per scene).
Each unit makes one perception update (a rendered frame, ``SimPerception``, then ~3 guidance and ~29
control steps) every ~2.9 s of simulated time (the 2.8 s period with its jitter), and most units run
to their time budget. The mean number of updates per unit of each scene is read from a run folder's
``episodes.jsonl`` (``--run``; a finished or partial run, whose ``run.json`` and episode sets also
give the camera, range, platform, scenes and start views), else it is the mean over the 6000 units
of our full run of 2026-12-16 (10 methods, under the oracle stop): Wild 1052, Suburban 558.

The script times, with ``Renderer(threads=1)`` (what each benchmark worker uses) at the paper's
640 x 480, on the start views of the first ``--poses`` episodes of each scene's benchmark set (the
run's, else the default generated one; per view the best of ``--repeats`` renders, interleaved):

* the frame as the benchmark renders it (depth and labels, ``rgb=False``);
* the frame as runs (``Renderer.render_runs``, what the benchmark renders since the speed issue);
* **the march alone**: the same kernel with ``_fill`` a no-op, so the column DDA, the y-buffer
  tests and the sky rows run, and no pixel of a surface is written. The variant is a second copy of
  ``taric.sim.render`` executed from its source without the numba cache, whose ``_fill`` is replaced
  (same parameters) before anything is compiled; each view checks that every pixel the real frame
  calls sky is sky in the variant too (the march is the same). It is never used elsewhere.

With this kernel a unit cannot cost less than its frames' march, whatever else is made faster:
the floor is the sum over scenes of 3000 units x updates per unit x march time (or the run frame's,
if that is less: a run frame is the march and its run records), over the cores.
It is optimistic: it takes the start views only and perfect scaling over the cores (two benchmark
workers on the 2 vCPUs here measured ~1.7x one). When it exceeds ``--minutes``, the target is out
of reach with the paper's frame on these cores.
"""

from __future__ import annotations

import argparse
import functools
import inspect
import json
import math
import platform
import statistics
import sys
import time
import types
from pathlib import Path

import numba
import numpy as np

import taric.sim.render as render_module
from taric.eval.episode_sets import make_episode_set
from taric.eval.runner import BenchmarkConfig, config_from_run, run_episode_set
from taric.geometry import pose_from_xy_yaw
from taric.policies import METHODS
from taric.sim.episode import camera_from_base_pose
from taric.sim.world import World

UNITS_PER_SCENE = 100 * 3 * len(METHODS)
DEFAULT_UPDATES = {"wild": 1052.0, "suburban": 558.0}


def march_only_module() -> types.ModuleType:
    """A copy of ``taric.sim.render`` whose ``_fill`` does nothing (not cached, compiled on use)."""
    source = inspect.getsource(render_module)
    if "cache=True" not in source:
        raise RuntimeError("taric.sim.render has no cached kernel: update this script")
    module = types.ModuleType("taric_render_march_only")
    sys.modules[module.__name__] = module  # dataclasses look their module up
    exec(compile(source.replace("cache=True", "cache=False"), module.__name__, "exec"), module.__dict__)
    parameters = ", ".join(inspect.signature(render_module._fill.py_func).parameters)
    exec(f"def _fill({parameters}):\n    return None\n", module.__dict__)
    module._fill = numba.njit(module._fill)  # resolved when _march_column first compiles
    return module


def updates_per_unit(run: Path | None) -> tuple[dict[str, float], str]:
    """Mean perception updates per unit of each scene: of the run folder, else of our full run."""
    if run is None:
        return dict(DEFAULT_UPDATES), "our full run, 2026-12-16"
    means = {}
    with (run / "episodes.jsonl").open() as lines:
        rows = [json.loads(line) for line in lines if line.strip()]
    for scene in sorted({row["scene"] for row in rows}):
        means[scene] = statistics.fmean(row["perception_updates"] for row in rows if row["scene"] == scene)
    if not means:
        raise SystemExit(f"{run}/episodes.jsonl holds no units")
    return means, f"{len(rows)} units of {run}"


def start_views(
    config: BenchmarkConfig, scene: str, count: int, run: Path | None
) -> tuple[World, list[np.ndarray]]:
    """The world and the camera poses at the starts of the first ``count`` episodes of the scene's
    benchmark set: the run's (``run``), else the one the benchmark generates."""
    world = config.scene.load(scene)
    if run is not None:
        episodes = run_episode_set(run, scene, config.platform).head(count)
    else:
        episodes = make_episode_set(world, config.platform, count, config.episode_set).episodes
    views = []
    for episode in episodes:
        x, y, yaw = episode.start_xy_yaw
        base = pose_from_xy_yaw(x, y, yaw, z_m=world.ground_at_point(x, y))
        views.append(camera_from_base_pose(base, config.episode.camera_height_m))
    return world, views


def frame_times_ms(renders, views: list[np.ndarray], repeats: int) -> list[float]:
    """Mean over the views of each render call's best frame time of ``repeats``, interleaved per
    view (so that a change in the machine's load hits all of them alike), in ms."""
    for render in renders:
        for view in views:
            render(view)  # compilation and caches
    best = np.full((len(renders), len(views)), np.inf)
    for _ in range(repeats):
        for j, view in enumerate(views):
            for i, render in enumerate(renders):
                start = time.perf_counter()
                render(view)
                best[i, j] = min(best[i, j], time.perf_counter() - start)
    return [1e3 * float(row.mean()) for row in best]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--run", type=Path, help="a benchmark run folder (run.json, episodes.jsonl)")
    parser.add_argument("--poses", type=int, default=24, help="start views per scene (1-100)")
    parser.add_argument("--repeats", type=int, default=3, help="renders per view and kernel (best)")
    parser.add_argument("--minutes", type=float, default=60.0, help="the target for the protocol")
    parser.add_argument("--cores", type=int, default=2)
    args = parser.parse_args()
    if not (1 <= args.poses <= 100 and args.repeats >= 1 and args.cores >= 1):
        parser.error("--poses must be in [1, 100], --repeats and --cores >= 1")
    if not (math.isfinite(args.minutes) and args.minutes > 0):
        parser.error(f"--minutes must be finite and > 0, actual value: {args.minutes}")
    if args.run is not None:
        missing = [name for name in ("run.json", "episodes.jsonl") if not (args.run / name).is_file()]
        if missing:
            parser.error(f"{args.run} is not a benchmark run folder: no {' and no '.join(missing)}")
        config = config_from_run(args.run)
    else:
        config = BenchmarkConfig()
    try:
        updates, source = updates_per_unit(args.run)
    except (KeyError, TypeError, ValueError) as error:
        parser.error(f"{args.run}/episodes.jsonl: a line without a valid perception_updates ({error})")
    scenes = [scene for scene in config.scenes if scene in updates]
    print(f"{platform.processor() or platform.machine()}, numba {numba.__version__}, one thread")
    total_updates = UNITS_PER_SCENE * sum(updates[scene] for scene in scenes)
    budget_ms = 1e3 * args.cores * args.minutes * 60.0 / total_updates
    print(
        f"{len(scenes) * UNITS_PER_SCENE} units, perception updates per unit "
        + ", ".join(f"{scene} {updates[scene]:.0f}" for scene in scenes)
        + f" ({source}): {args.minutes:g} min on {args.cores} cores leave {budget_ms:.2f} ms "
        "per update on average, everything included"
    )
    camera = config.episode.camera()
    range_m = config.episode.max_range_m
    march = march_only_module()
    floor_s = 0.0
    for scene in scenes:
        world, views = start_views(config, scene, args.poses, args.run)
        renderers = (
            render_module.Renderer(world, camera, max_range_m=range_m, threads=1),
            march.Renderer(world, camera, max_range_m=range_m, threads=1),
        )
        for view in views:
            sky = renderers[0].render(view, rgb=False).terrain == render_module.SKY
            if not np.all(renderers[1].render(view, rgb=False).terrain[sky] == render_module.SKY):
                raise RuntimeError("the march-only kernel marches differently: update this script")
        fast, march_only = renderers
        frame_ms, march_ms, runs_ms = frame_times_ms(
            (
                functools.partial(fast.render, rgb=False),
                functools.partial(march_only.render, rgb=False),
                fast.render_runs,
            ),
            views,
            args.repeats,
        )
        floor_s += 1e-3 * min(march_ms, runs_ms) * UNITS_PER_SCENE * updates[scene] / args.cores
        print(
            f"{scene} {camera.width}x{camera.height}, {len(views)} start views: labels-only frame "
            f"{frame_ms:.2f} ms, march alone {march_ms:.2f} ms, run frame (the benchmark's) "
            f"{runs_ms:.2f} ms"
        )
    verdict = "over" if floor_s > 60.0 * args.minutes else "within"
    print(
        f"the march alone takes {floor_s / 60.0:.0f} min of the protocol on {args.cores} cores "
        f"(perfect scaling assumed): {verdict} the {args.minutes:g} min target"
    )


if __name__ == "__main__":
    main()
