"""CPU cost per perception update of benchmark units, by part, and the protocol time it projects.

    python benchmarks/update_cost.py [--scenes wild,suburban] [--episodes 2] [--methods taric]
                                     [--run DIR] [--worker-speedup 1.7]

Runs the first ``--episodes`` episodes of each scene's default episode set (seed 0, the default
``BenchmarkConfig``: the protocol's scenes, ``EpisodeConfig`` and ``SimPerception`` at the default
profile) for each of ``--methods``, in this process, one unit at a time, exactly as a benchmark
worker runs them (``taric.eval.pool.prepare_unit``). Each part of the step loop is timed where it
is called:

* **render**: ``Renderer.render_runs`` (the labels-only frame of every capture, as runs) and
  ``Renderer.render``;
* **perception**: the policy's ``perceive`` (``SimPerception``'s three answers and the reading of
  them);
* **policy**: the policy's ``update`` and ``guide`` (cues, memory, grounding);
* **robot**: ``Robot.step`` (kinematics, odometry, terrain at every 0.1 s control tick);
* **checks**: the stop rule and the step record (ground-truth visibility, distances);
* **other**: the rest of ``run_episode`` (the loop itself, commands).

A unit's preparation (``prepare_unit``: its perception, policy and random streams) is timed apart
and printed per unit; a reference's ground-truth route field is built at its first capture, so it
counts as perception (about 1.2 s a unit, once).

Each part's time is divided by the units' perception updates (ms per update); the parts add up to
the units' wall time within the timers' own overhead (a few microseconds per call). The figure to
compare with issue targets is the total, one process, on a quiet machine.

``--run DIR`` (a ``taric benchmark`` folder) projects that run's CPU time from its records'
perception updates at the measured cost per update of each scene, and prints it beside the run's
own measured time (the sum of its units' wall times in ``timings.jsonl``, which with two workers
on two cores include what the other worker took of the machine), and then the full
protocol (2 scenes x 100 episodes x 3 seeds x every method, at that run's mean updates per unit
and scene) in one process and with two workers at ``--worker-speedup`` times one (two workers
share two cores; the issue's figure is 1.7).
"""

from __future__ import annotations

import argparse
import functools
import json
import statistics
import time
from collections import Counter, defaultdict
from pathlib import Path

from taric.eval.episode_sets import make_episode_set
from taric.eval.pool import Task, prepare_unit
from taric.eval.results import TIMINGS_FILE, read_results
from taric.eval.runner import BenchmarkConfig
from taric.policies import METHODS
from taric.sim import episode as episode_module
from taric.sim.render import Renderer
from taric.sim.robot import Robot

PARTS = ("render", "perception", "policy", "robot", "checks", "other")
FULL_EPISODES, FULL_SEEDS = 100, 3


class Timers:
    """Seconds spent per part (``Counter``), filled by the wrappers of ``timed``. A call of a part
    made inside a call of the same part (``TaricNavigator.update`` calls its own ``guide``) is
    counted once, by the outer call."""

    def __init__(self) -> None:
        self.seconds: Counter[str] = Counter()
        self._open: Counter[str] = Counter()

    def timed(self, part: str, function):
        @functools.wraps(function)
        def wrapper(*args, **kwargs):
            if self._open[part]:
                return function(*args, **kwargs)
            self._open[part] += 1
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                self.seconds[part] += time.perf_counter() - start
                self._open[part] -= 1

        return wrapper


def install(timers: Timers) -> None:
    """Wrap the shared parts (classes and module functions) of this process once."""
    Renderer.render = timers.timed("render", Renderer.render)
    Renderer.render_runs = timers.timed("render", Renderer.render_runs)
    Robot.step = timers.timed("robot", Robot.step)
    rule = episode_module.StopRule
    for name in ("reached", "reached_by", "note", "stuck"):
        setattr(rule, name, timers.timed("checks", getattr(rule, name)))
    episode_module._record = timers.timed("checks", episode_module._record)


def measure(config: BenchmarkConfig) -> dict:
    """Per scene of ``config``: {"updates", "units", "wall_s", part: seconds} of its methods on the
    first ``n_episodes`` episodes, seed 0."""
    n = config.n_episodes
    timers = Timers()
    install(timers)
    out: dict[str, dict] = {}
    for scene in config.scenes:
        world = config.scene.load(scene)
        episodes = make_episode_set(world, config.platform, n, config.episode_set).episodes
        before = Counter(timers.seconds)
        updates, wall, setup = 0, 0.0, 0.0
        for method in config.methods:
            for episode in episodes:
                start = time.perf_counter()
                unit = prepare_unit(Task(config, method, 0, episode))
                setup += time.perf_counter() - start
                policy = unit.policy
                policy.perceive = timers.timed("perception", policy.perceive)  # type: ignore[method-assign]
                policy.update = timers.timed("policy", policy.update)  # type: ignore[method-assign]
                policy.guide = timers.timed("policy", policy.guide)  # type: ignore[method-assign]
                start = time.perf_counter()
                result = unit.run()
                wall += time.perf_counter() - start
                updates += result.perception_updates
        spent = {part: timers.seconds[part] - before[part] for part in PARTS[:-1]}
        spent["other"] = wall - sum(spent.values())
        out[scene] = {
            "updates": updates,
            "units": n * len(config.methods),
            "wall_s": wall,
            "setup_s": setup,
            **spent,
        }
    return out


def report(costs: dict) -> None:
    print("| scene | units | updates | " + " | ".join(PARTS) + " | total |")
    print("|---|---|---|" + "---|" * (len(PARTS) + 1))
    for scene, c in costs.items():
        per = [1e3 * c[p] / max(c["updates"], 1) for p in PARTS]
        cells = " | ".join(f"{v:.2f}" for v in per)
        print(f"| {scene} | {c['units']} | {c['updates']} | {cells} | {sum(per):.2f} |")
    print("(ms of one process per perception update)")
    for scene, c in costs.items():
        print(
            f"{scene}: preparing a unit (prepare_unit: perception, policy, streams; not in the table) "
            f"{1e3 * c['setup_s'] / max(c['units'], 1):.0f} ms"
        )


def project(costs: dict, run_dir: Path, speedup: float) -> None:
    records = read_results(run_dir)
    timings = [json.loads(line) for line in (run_dir / TIMINGS_FILE).read_text().splitlines() if line]
    updates: dict[str, list[int]] = defaultdict(list)
    for r in records:
        updates[r["scene"]].append(int(r["perception_updates"]))
    measured = sum(t["wall_s"] for t in timings)
    missing = sorted(set(updates) - set(costs))
    if missing:
        raise SystemExit(f"--run has scenes {missing} that were not measured; add them to --scenes")
    per_update = {s: sum(costs[s][p] for p in PARTS) / max(costs[s]["updates"], 1) for s in costs}
    projected = sum(per_update[s] * sum(u) for s, u in updates.items())
    print(
        f"\n{run_dir}: {len(records)} units, {sum(map(sum, updates.values()))} perception updates; "
        f"projected at this machine's cost per update {projected:.0f} s of one process, measured "
        f"{measured:.0f} s (the sum of its units' wall times; with two workers on two cores each unit's "
        f"wall time includes what the other worker took of the machine)"
    )
    full = sum(
        per_update[s] * statistics.mean(u) * FULL_EPISODES * FULL_SEEDS * len(METHODS)
        for s, u in updates.items()
    )
    units = len(updates) * FULL_EPISODES * FULL_SEEDS * len(METHODS)
    print(
        f"full protocol ({units} units at the run's mean updates per unit and scene): "
        f"{full / 3600:.2f} h in one process, {full / 3600 / speedup:.2f} h with two workers "
        f"at {speedup:g}x one"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenes", default="wild,suburban")
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--methods", default="taric", help=f"comma-separated, from {', '.join(METHODS)}")
    parser.add_argument("--run", type=Path, default=None, help="a benchmark folder to project")
    parser.add_argument("--worker-speedup", type=float, default=1.7)
    args = parser.parse_args()
    methods = args.methods.split(",")
    unknown = sorted(set(methods) - set(METHODS))
    if unknown:
        parser.error(f"unknown methods {unknown}; valid: {', '.join(METHODS)}")
    if args.episodes < 1 or args.worker_speedup <= 0:
        parser.error("--episodes must be >= 1 and --worker-speedup > 0")
    config = BenchmarkConfig(
        scenes=tuple(args.scenes.split(",")), methods=tuple(methods), n_episodes=args.episodes
    )
    start = time.perf_counter()
    costs = measure(config)
    report(costs)
    if args.run is not None:
        project(costs, args.run, args.worker_speedup)
    print(f"[{time.perf_counter() - start:.0f} s]")


if __name__ == "__main__":
    main()
