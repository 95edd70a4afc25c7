"""``taric demo``: one simulated episode with ``TaricNavigator`` and a PNG of how it went.

It sits above both the simulator (``taric.sim``) and the figures (``taric.viz``), which import
neither it nor each other's higher layers: ``taric.viz`` reads ``taric.sim.world``, ``taric.sim``
imports nothing of ``taric.viz``.

Every random stream (the navigator's memory, the perception noise, the robot's drift and the
perception jitter) is seeded from (seed, episode, stream), so the same command gives the same
episode, and another method on the same (seed, episode) sees the same world, start and noise.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from taric.config import TaricConfig
from taric.navigator import TaricNavigator
from taric.perception.base import Perception
from taric.sim.episode import EpisodeConfig, EpisodeResult, run_episode
from taric.sim.episodes import sample_episode
from taric.sim.perception import SimPerception
from taric.sim.render import Renderer
from taric.sim.scenes import load_scene
from taric.sim.streams import rng_for
from taric.viz.annotate import annotate_perception
from taric.viz.episode_plot import plot_episode

__all__ = ["DemoOutput", "rng_for", "run_sim_demo"]


_EGO_VIEWS = 4
_KEEP_EVERY = 8
_LOG_EVERY_S = 300.0
"""Simulated seconds between progress lines when the output is not a terminal."""


class _Progress:
    """One line, rewritten in place on a terminal (a new line every ``_LOG_EVERY_S`` simulated seconds
    elsewhere): simulated time, distance to the goal by odometry, the navigator's mode, its updates."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.tty = sys.stdout.isatty()
        self.last_s = -math.inf
        self.wall_start = time.perf_counter()
        self.written = False

    def update(self, stamp_s: float, distance_m: float, mode: str, updates: int) -> None:
        if not self.enabled or (not self.tty and stamp_s - self.last_s < _LOG_EVERY_S):
            return
        self.last_s = stamp_s
        line = (
            f"  t {stamp_s:5.0f} s | {distance_m:4.0f} m to the goal | {mode:11s} | "
            f"{updates} updates | {time.perf_counter() - self.wall_start:4.1f} s wall"
        )
        print(f"\r{line}" if self.tty else line, end="" if self.tty else "\n", flush=True)
        self.written = True

    def close(self) -> None:
        if self.enabled and self.tty and self.written:
            print(flush=True)


@dataclass(frozen=True)
class DemoOutput:
    result: EpisodeResult
    figure_path: Path

    def summary(self) -> str:
        r = self.result
        e = r.episode
        outcome = "SUCCESS" if r.success else f"FAILURE ({r.termination})"
        visible = np.mean(r.visible) if r.steps else 0.0
        return (
            f"{outcome}: {e.scene} episode {e.index}, {e.platform}, goal '{e.goal_phrase}', "
            f"final distance {r.final_distance_m:.1f} m, path {r.path_length_m:.0f} m "
            f"(shortest {e.shortest_path_m:.0f} m), {r.duration_s:.0f} s simulated, "
            f"goal visible {100 * visible:.0f} % of steps, {r.perception_updates} perception updates "
            f"({r.perception_failures} degraded); figure: {self.figure_path}"
        )


def run_sim_demo(
    *,
    scene: str = "wild",
    platform: str = "scout_mini",
    episode: int = 0,
    seed: int = 0,
    out_dir: str | Path = "runs/demo",
    config: TaricConfig | None = None,
    perception: Perception | None = None,
    episode_config: EpisodeConfig | None = None,
    cache_dir: str | Path | None = None,
    verbose: bool = False,
    rerun_path: str | Path | None = None,
) -> DemoOutput:
    """Run one episode of ``scene`` and write ``out_dir/demo.png``; with ``rerun_path``, also a
    Rerun recording of the episode (extra ``[viz]``; ``taric.viz.rerun_log``)."""
    world = load_scene(scene, 0, cache_dir=cache_dir)
    episode_config = episode_config or EpisodeConfig()
    record = sample_episode(world, platform, episode, seed, config=episode_config)
    camera = episode_config.camera()
    perception = perception or SimPerception(world, rng_for(seed, episode, "perception"))
    config = config or TaricConfig.for_platform(platform)
    navigator = TaricNavigator(config, perception, camera, rng_for(seed, episode, "navigator"))
    if verbose:
        print(f"{scene} episode {episode}: {record.instruction}")
        print(
            f"start {record.start_xy_yaw[:2]}, goal {record.goal_phrase}, "
            f"shortest path {record.shortest_path_m:.0f} m"
        )
    views: list[Image.Image] = []
    captions: list[str] = []
    goal_xy = np.asarray(world.objects[record.goal_index].position_m[:2], dtype=np.float64)
    progress = _Progress(enabled=verbose)

    def keep_view(result, guidance) -> None:
        stamp = result.obs.stamp_s
        distance = float(np.linalg.norm(result.obs.world_from_base[:2, 3] - goal_xy))
        progress.update(stamp, distance, guidance.mode, navigator.stats.steps)
        if navigator.stats.steps % _KEEP_EVERY == 1:
            views.append(annotate_perception(result, guidance, config).resize((320, 240)))
            seen = "goal cue" if guidance.visible else "no goal cue"
            captions.append(f"t = {stamp:.0f} s, {distance:.0f} m to go\n{guidance.mode} mode, {seen}")

    on_update = keep_view
    logger = None
    if rerun_path is not None:
        from taric.viz.rerun_log import RerunLogger, episode_callback

        logger = RerunLogger(rerun_path, application_id="taric-demo")
        logger.log_world(world)
        log_update = episode_callback(logger, navigator)

        def on_update(result, guidance) -> None:
            keep_view(result, guidance)
            log_update(result, guidance)

    try:
        result = run_episode(
            world,
            record,
            navigator,
            rng_for(seed, episode, "episode"),
            episode_config,
            Renderer(world, camera, max_range_m=episode_config.max_range_m),
            on_update=on_update,
        )
    finally:
        progress.close()
        if logger is not None:
            logger.close()
    picks: NDArray[np.int_] | list[int] = (
        np.linspace(0, len(views) - 1, min(_EGO_VIEWS, len(views))).round().astype(int) if views else []
    )
    goal = world.objects[record.goal_index]
    figure = plot_episode(
        world,
        result.positions,
        result.visible,
        goal.position_m[:2],
        Path(out_dir) / "demo.png",
        title=f"{scene} #{episode} ({platform}): {record.instruction}\n{result.termination}, "
        f"path {result.path_length_m:.0f} m, shortest {record.shortest_path_m:.0f} m",
        success=result.success,
        ego_views=[views[i] for i in picks],
        ego_captions=[captions[i] for i in picks],
    )
    return DemoOutput(result=result, figure_path=figure)
