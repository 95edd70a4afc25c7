"""Wall time of one full sim-grounded perception step at 640x480 on rendered *Wild* frames.

    python benchmarks/bench_sim_perception.py [--frames 12] [--repeats 15] [--scene wild] [--pixels]

A step is what ``TaricNavigator.perceive`` asks of ``SimPerception`` for one frame: the 1x4
exploration strips (``score_tiles``), the goal pyramid over the whole image (``score_pyramid``:
one ``score_tiles`` call with 126 boxes) and ``score_sectors(obs, 10)``. Frames are rendered from
random poses on ground the wheeled robot can enter, 15-120 m from each goal of the scene and facing
it (camera 0.8 m above the ground, 90 deg hfov); every step is timed on a fresh ``Observation`` of its frame,
as the simulator makes one per capture (so the first call, exploration, also pays for the per-frame
work the three calls share). The frames are ``RunFrame``s, as the benchmark renders them
(``Renderer.render_runs``); ``--pixels`` times the same steps on the pixel frames too, for the
comparison (the statistics are the same, see ``SimPerception``). The episode budget (<= 3 s of
wall time for 600-1000 m at one step every 2.8 s of simulated time) allows about 2.5 ms per step.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time

import numpy as np

from taric.cues import image_box, tile_boxes
from taric.geometry import PinholeCamera
from taric.sim.episode import camera_from_base_pose
from taric.sim.perception import SimPerception
from taric.sim.render import Renderer, RunFrame, level_camera_pose
from taric.sim.scenes import load_scene
from taric.sim.world import PLATFORMS, World
from taric.types import Observation

CAMERA_HEIGHT_M = 0.8
N_SECTORS = 10


def frames(
    world: World, camera: PinholeCamera, count: int, rng: np.random.Generator, *, runs: bool = True
) -> list[Observation]:
    """Observations of frames rendered on enterable ground 15-120 m from the scene's goals, facing
    them: run frames, or with ``runs=False`` pixel frames."""
    renderer = Renderer(world, camera, max_range_m=500.0)
    enterable = PLATFORMS["scout_mini"].can_enter()
    out = []
    for i in range(count):
        goal = np.asarray(world.objects[world.pois[i % len(world.pois)]].position_m[:2])
        while True:
            bearing = rng.uniform(-math.pi, math.pi)
            xy = goal + rng.uniform(15.0, 120.0) * np.array([math.cos(bearing), math.sin(bearing)])
            yaw = math.atan2(*(goal - xy)[::-1]) + rng.uniform(-0.3, 0.3)
            ahead = xy + np.array([math.cos(yaw), math.sin(yaw)]) * np.arange(1, 4)[:, None]
            if enterable[world.terrain_at(np.vstack([xy, ahead]))].all():
                break
        ground = float(world.ground_at(xy[None])[0])
        pose = level_camera_pose(float(xy[0]), float(xy[1]), yaw, ground + CAMERA_HEIGHT_M)
        frame = renderer.render_runs(pose) if runs else renderer.render(pose)
        world_from_base = pose @ np.linalg.inv(camera_from_base_pose(np.eye(4), CAMERA_HEIGHT_M))
        out.append(
            Observation(
                rgb=frame.rgb
                if frame.rgb is not None
                else np.zeros((camera.height, camera.width, 3), np.uint8),
                stamp_s=float(i),
                camera=camera,
                world_from_cam=pose,
                world_from_base=world_from_base,
                extras={"frame": frame},
            )
        )
    return out


def step(sim: SimPerception, obs: Observation, strips: np.ndarray) -> None:
    assert sim.phrases is not None
    sim.score_tiles(obs, strips, sim.phrases.exploration)
    sim.score_pyramid(obs, image_box(obs.camera), sim.phrases.goal)
    sim.score_sectors(obs, N_SECTORS)


def fresh(obs: Observation) -> Observation:
    """A new Observation of the same frame arrays (what the simulator hands over per capture)."""
    frame = obs.extras["frame"]
    if isinstance(frame, RunFrame):
        clone = dataclasses.replace(frame)
    else:
        clone = type(frame)(frame.rgb, frame.depth_m, frame.terrain, frame.object_id)
    return Observation(
        rgb=obs.rgb,
        stamp_s=obs.stamp_s,
        camera=obs.camera,
        world_from_cam=obs.world_from_cam,
        world_from_base=obs.world_from_base,
        extras={"frame": clone},
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--repeats", type=int, default=15, help="timed steps per frame")
    parser.add_argument("--scene", default="wild", choices=("wild", "suburban"))
    parser.add_argument("--cache-dir", default=None, help="scene cache (load_scene's default if unset)")
    parser.add_argument("--pixels", action="store_true", help="also time the steps on pixel frames")
    args = parser.parse_args()

    world = load_scene(args.scene, 0, cache_dir=args.cache_dir)
    camera = PinholeCamera.from_hfov(640, 480, math.radians(90.0))
    kinds = [("runs", True)] + ([("pixels", False)] if args.pixels else [])
    for kind, runs in kinds:
        observations = frames(world, camera, args.frames, np.random.default_rng(0), runs=runs)
        time_steps(world, camera, observations, args.repeats, f"{kind}, scene {args.scene!r}")


def time_steps(
    world: World, camera: PinholeCamera, observations: list[Observation], repeats: int, label: str
) -> None:
    goal = world.objects[world.pois[0]].name
    sim = SimPerception(world, np.random.default_rng(0))
    sim.parse_instruction(f"Go to the {goal}. Follow the path through the woods, past the bridge.")
    assert sim.phrases is not None
    strips = tile_boxes(image_box(camera), 1, 4)
    for obs in observations[:2]:  # warm-up: numba compilation or cache load
        step(sim, fresh(obs), strips)

    parts = {
        "exploration": lambda obs: sim.score_tiles(obs, strips, sim.phrases.exploration),
        "pyramid": lambda obs: sim.score_pyramid(obs, image_box(camera), sim.phrases.goal),
        "sectors": lambda obs: sim.score_sectors(obs, N_SECTORS),
    }
    totals, per_part = [], {name: [] for name in parts}
    for obs in observations:
        for _ in range(repeats):
            current = fresh(obs)
            start = time.perf_counter()
            for name, call in parts.items():
                t0 = time.perf_counter()
                call(current)
                per_part[name].append(time.perf_counter() - t0)
            totals.append(time.perf_counter() - start)
    print(f"sim perception step, {camera.width}x{camera.height}, {label}, {len(totals)} steps")
    for name, times in per_part.items():
        print(f"  {name:<12} median {1e3 * statistics.median(times):7.3f} ms")
    print(f"  {'full step':<12} median {1e3 * statistics.median(totals):7.3f} ms (budget 2.5 ms)")


if __name__ == "__main__":
    main()
