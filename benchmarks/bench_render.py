"""Frames per second of the simulator's renderer on a synthetic 1.6 km world.

    python benchmarks/bench_render.py [--frames 200] [--cells 3200] [--threads N] [--scenes]

The world (``--cells`` squared cells of 0.5 m, 3200 -> 1.6 km) is built here, not by the scene
generators: grass, a road grid, a lake, random buildings (6-20 m, each an object), trees and bushes,
and a few red and blue points of interest. The camera (90 deg hfov, 1 m above the ground, range
500 m) cycles through poses on the roads and in the open; the figure is the median over ``--frames``
renders after a warm-up (which includes the numba compilation, or loading it from the cache).

``--scenes`` times the real scenes instead (``load_scene("wild", 0)`` and ``"suburban"``), as the
simulator sees them: 12 level poses 0.8 m above bare, open cells (no column, no object, not water),
random yaw, range 1200 m; at 640 x 480 also without the colour image (``rgb=False``, as the benchmark
renders for ``SimPerception``). The machine is usually shared: compare before and after in one quiet
moment, and repeat.
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import time

import numba
import numpy as np

from taric.geometry import PinholeCamera
from taric.sim.render import Renderer, level_camera_pose
from taric.sim.scenes import load_scene
from taric.sim.world import TERRAIN, Terrain, World, WorldObject

CELL_M = 0.5
CAMERA_HEIGHT_M = 1.0


def synthetic_world(n_cells: int, rng: np.random.Generator) -> World:
    """Grass with a road grid every 100 m, a lake, buildings between the roads, trees, bushes, POIs."""
    terrain = np.full((n_cells, n_cells), Terrain.GRASS, dtype=np.uint8)
    top = np.zeros((n_cells, n_cells), dtype=np.float32)
    object_id = np.full((n_cells, n_cells), -1, dtype=np.int32)
    objects: list[WorldObject] = []
    block = int(100 / CELL_M)
    road = int(8 / CELL_M)
    for start in range(0, n_cells, block):
        terrain[start : start + road, :] = Terrain.PAVED
        terrain[:, start : start + road] = Terrain.PAVED
    lake = slice(n_cells // 2, n_cells // 2 + n_cells // 8)
    terrain[lake, lake] = Terrain.WATER

    def free(r0: int, c0: int, h: int, w: int) -> bool:
        return bool(np.all(terrain[r0 : r0 + h, c0 : c0 + w] == Terrain.GRASS))

    def place(kind: Terrain, r0: int, c0: int, h: int, w: int, height_m: float, obj: WorldObject | None):
        terrain[r0 : r0 + h, c0 : c0 + w] = kind
        top[r0 : r0 + h, c0 : c0 + w] = height_m
        if obj is not None:
            object_id[r0 : r0 + h, c0 : c0 + w] = len(objects)
            objects.append(obj)

    n_buildings = n_cells * n_cells // 20_000
    for i in range(n_buildings):
        h, w = rng.integers(16, 60, size=2)
        r0, c0 = rng.integers(0, n_cells - 60, size=2)
        if free(r0, c0, h, w):
            tint = rng.integers(-15, 15)
            colour = tuple(int(c + tint) for c in TERRAIN[Terrain.BUILDING].colour)
            position = ((c0 + w / 2) * CELL_M, (r0 + h / 2) * CELL_M, 0.0)
            building = WorldObject(f"building {i}", "building", position, colour)  # type: ignore[arg-type]
            place(Terrain.BUILDING, r0, c0, h, w, float(rng.uniform(6, 20)), building)
    for kind, count, size, height in ((Terrain.TREE, 40, 6, 8.0), (Terrain.BUSH, 40, 3, 1.2)):
        for _ in range(n_cells * n_cells // 1000 * count // 40):
            r0, c0 = rng.integers(0, n_cells - size, size=2)
            if free(r0, c0, size, size):
                place(kind, r0, c0, size, size, height * float(rng.uniform(0.7, 1.3)), None)
    for i, colour in enumerate(((200, 30, 30), (30, 60, 200), (220, 40, 40))):
        r0, c0 = rng.integers(n_cells // 4, 3 * n_cells // 4, size=2)
        poi = WorldObject(f"poi {i}", "poi", ((c0 + 2) * CELL_M, (r0 + 2) * CELL_M, 0.0), colour)
        place(Terrain.BUILDING, r0, c0, 4, 4, 3.0, poi)
    ground = np.zeros_like(top)
    return World("bench", 0, CELL_M, (0.0, 0.0), terrain, ground, top, object_id, objects)


def poses(world: World, rng: np.random.Generator, count: int) -> list[np.ndarray]:
    """Level camera poses on traversable cells, random yaw, away from the border."""
    out = []
    size = world.size_m[0]
    while len(out) < count:
        x, y = rng.uniform(0.25 * size, 0.75 * size, size=2)
        if world.terrain_at(np.array([x, y])) in (Terrain.PAVED, Terrain.GRASS):
            out.append(level_camera_pose(x, y, float(rng.uniform(-math.pi, math.pi)), CAMERA_HEIGHT_M))
    return out


def scene_poses(world: World, rng: np.random.Generator, count: int) -> list[np.ndarray]:
    """Level poses 0.8 m above bare open cells anywhere in a scene, random yaw."""
    out = []
    while len(out) < count:
        row, col = (int(v) for v in rng.integers(0, world.shape[0], size=2))
        bare = world.top_m[row, col] - world.ground_m[row, col] < 0.05 and world.object_id[row, col] < 0
        if bare and world.terrain[row, col] != Terrain.WATER:
            x, y = (np.array([col, row]) + 0.5) * world.cell_m + np.asarray(world.origin_m)
            yaw = float(rng.uniform(-math.pi, math.pi))
            out.append(level_camera_pose(x, y, yaw, float(world.top_m[row, col]) + 0.8))
    return out


def median_fps(renderer: Renderer, pose_list: list[np.ndarray], frames: int, *, rgb: bool = True) -> float:
    for pose in pose_list:
        renderer.render(pose, rgb=rgb)  # warm-up (JIT) and caches
    samples = []
    for i in range(frames):
        pose = pose_list[i % len(pose_list)]
        start = time.perf_counter()
        renderer.render(pose, rgb=rgb)
        samples.append(time.perf_counter() - start)
    return 1.0 / statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="timed frames per image size")
    parser.add_argument("--cells", type=int, default=3200, help="world side in cells of 0.5 m")
    parser.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS, help="numba threads")
    parser.add_argument("--scenes", action="store_true", help="time the Wild and Suburban scenes")
    args = parser.parse_args()
    numba.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    if args.scenes:
        print(f"{platform.processor() or platform.machine()}, numba {numba.__version__}, "
              f"{numba.get_num_threads()} threads")  # fmt: skip
        for name in ("wild", "suburban"):
            world = load_scene(name, 0)
            pose_list = scene_poses(world, rng, 12)
            for width, height, rgb in ((160, 120, True), (640, 480, True), (640, 480, False)):
                camera = PinholeCamera.from_hfov(width, height, math.radians(90.0))
                renderer = Renderer(world, camera, max_range_m=1200.0)
                fps = median_fps(renderer, pose_list, args.frames, rgb=rgb)
                what = "" if rgb else " depth + labels only (rgb=False),"
                print(
                    f"{name} {width}x{height},{what} range 1200 m: {fps:7.1f} fps "
                    f"(median of {args.frames} frames)"
                )
        return
    start = time.perf_counter()
    world = synthetic_world(args.cells, rng)
    print(
        f"world {args.cells} x {args.cells} cells ({world.size_m[0] / 1000:.1f} km), "
        f"{len(world.objects)} objects, built in {time.perf_counter() - start:.1f} s"
    )
    print(f"{platform.processor() or platform.machine()}, numba {numba.__version__}, "
          f"{numba.get_num_threads()} threads")  # fmt: skip
    pose_list = poses(world, rng, 8)
    for width, height in ((160, 120), (640, 480)):
        camera = PinholeCamera.from_hfov(width, height, math.radians(90.0))
        fps = median_fps(Renderer(world, camera, max_range_m=500.0), pose_list, args.frames)
        print(f"render {width}x{height}, range 500 m: {fps:7.1f} fps (median of {args.frames} frames)")


if __name__ == "__main__":
    main()
