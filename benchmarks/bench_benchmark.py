"""Episodes per minute of ``taric benchmark`` with 1 and 2 workers, and the full protocol's time.

    python benchmarks/bench_benchmark.py [--scenes wild,suburban] [--episodes 1] [--methods all]
                                         [--workers 1,2] [--time-budget-s S]

Runs the real protocol's units (1600 m scenes, the default ``EpisodeConfig``, ``SimPerception``)
for the first ``--episodes`` episodes of each scene, every method, seed 0, through
``run_benchmark`` into a fresh temporary folder per worker count (the episode sets are generated
before timing and replayed as episode files; the scenes come from the default cache). The wall
time includes the worker start-up. The extrapolation assumes the sampled episodes are typical:
2 scenes x 100 episodes x 3 seeds x 10 methods = 6000 units.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from taric.eval.episode_sets import make_episode_set, save_episode_set
from taric.eval.runner import BenchmarkConfig, SceneSpec, read_results, run_benchmark
from taric.policies import METHODS
from taric.sim.episode import EpisodeConfig

FULL_UNITS = 2 * 100 * 3 * len(METHODS)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenes", default="wild,suburban")
    parser.add_argument("--episodes", type=int, default=1, help="episodes per scene")
    parser.add_argument("--methods", default="all")
    parser.add_argument("--workers", default="1,2")
    parser.add_argument("--time-budget-s", type=float, default=None, help="default: the protocol's")
    args = parser.parse_args()
    methods = METHODS if args.methods == "all" else tuple(args.methods.split(","))
    scenes = tuple(args.scenes.split(","))
    config = BenchmarkConfig(
        scenes=scenes,
        methods=methods,
        seeds=(0,),
        n_episodes=args.episodes,
        episode=EpisodeConfig(time_budget_s=args.time_budget_s),
        scene=SceneSpec(),
    )
    with tempfile.TemporaryDirectory() as folder:
        files = []
        for scene in scenes:
            world = config.scene.load(scene)
            episode_set = make_episode_set(world, config.platform, args.episodes, config.episode_set)
            files.append(str(save_episode_set(episode_set, Path(folder) / f"{scene}.json")))
        config = replace(config, episode_files=tuple(files))
        for workers in (int(w) for w in args.workers.split(",")):
            out = Path(folder) / f"w{workers}"
            start = time.perf_counter()
            summary = run_benchmark(config, out, workers=workers, progress=False)
            wall_s = time.perf_counter() - start
            records = read_results(out)
            simulated_s = sum(r["duration_s"] for r in records)
            per_minute = 60.0 * summary.ran / wall_s
            if args.time_budget_s is None:
                estimate = f"full protocol ({FULL_UNITS} episodes): {FULL_UNITS / per_minute:.0f} min"
            else:  # shorter episodes than the protocol's: no estimate of it
                estimate = f"budget {args.time_budget_s:g} s, not the protocol's: no full-protocol estimate"
            print(
                f"workers={workers}: {summary.ran} episodes in {wall_s:.1f} s = "
                f"{per_minute:.1f} episodes/min ({simulated_s / wall_s:.0f}x real time); {estimate}"
            )


if __name__ == "__main__":
    main()
