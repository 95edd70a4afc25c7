"""Known answers of the column renderer: analytic depths, occlusion, projection, yaw, range, errors.

The worlds are built here: 400 x 400 cells of 0.5 m (x in [0, 200), y in [-100, 100)), flat paved
ground at 0 m, with boxes added per test. The default camera is 640 x 480 with a 90 deg hfov
(fx = fy = 320, cx = 320, cy = 240).
"""

from __future__ import annotations

import hashlib
import math

import numba
import numpy as np
import pytest

from taric.geometry import PinholeCamera, invert_pose, transform_points
from taric.sim.render import (
    DEFAULT_CAMERA,
    FACE_SHADE_X,
    FACE_SHADE_Y,
    SKY,
    Frame,
    Renderer,
    RunFrame,
    level_camera_pose,
)
from taric.sim.scenes import load_scene
from taric.sim.world import Terrain, World, WorldObject

CELL_M = 0.5
CAMERA = DEFAULT_CAMERA
ORIGIN = (0.0, -100.0)


def flat_world(n_cells: int = 400, objects: tuple[WorldObject, ...] = ()) -> World:
    shape = (n_cells, n_cells)
    return World(
        name="test",
        seed=0,
        cell_m=CELL_M,
        origin_m=ORIGIN,
        terrain=np.full(shape, Terrain.PAVED, dtype=np.uint8),
        ground_m=np.zeros(shape, dtype=np.float32),
        top_m=np.zeros(shape, dtype=np.float32),
        object_id=np.full(shape, -1, dtype=np.int32),
        objects=list(objects),
    )


def add_box(
    world: World,
    x_m: tuple[float, float],
    y_m: tuple[float, float],
    top_m: float,
    terrain: Terrain = Terrain.BUILDING,
    object_id: int = -1,
) -> None:
    """Raise the cells covering [x0, x1) x [y0, y1) (edges on cell boundaries) to ``top_m``."""
    c0, c1 = (round((x - world.origin_m[0]) / world.cell_m) for x in x_m)
    r0, r1 = (round((y - world.origin_m[1]) / world.cell_m) for y in y_m)
    world.terrain[r0:r1, c0:c1] = terrain
    world.top_m[r0:r1, c0:c1] = top_m
    world.object_id[r0:r1, c0:c1] = object_id


def thing(name: str, colour: tuple[int, int, int] = (200, 30, 30)) -> WorldObject:
    return WorldObject(name=name, kind="poi", position_m=(0.0, 0.0, 0.0), colour=colour)


def pixel_columns_of(
    world_from_cam: np.ndarray, corners_xy: list[tuple[float, float]]
) -> tuple[float, float]:
    """Projected u range of a box's footprint (a level camera's u does not depend on height)."""
    points_in_world = np.array([(x, y, 0.0) for x, y in corners_xy])
    pixels, in_front = CAMERA.project(transform_points(invert_pose(world_from_cam), points_in_world))
    assert in_front.all()
    return float(pixels[:, 0].min()), float(pixels[:, 0].max())


def runs(values: np.ndarray) -> list:
    """Run-length values of a 1-D sequence (the distinct consecutive entries)."""
    keep = np.concatenate([[True], values[1:] != values[:-1]])
    return values[keep].tolist()


# -- geometry ---------------------------------------------------------------------------------------


def test_flat_ground_depth_is_analytic_and_sky_above_the_horizon() -> None:
    height_m = 1.2
    pose = level_camera_pose(10.0, 0.0, 0.0, height_m)
    frame = Renderer(flat_world(), CAMERA).render(pose)

    v = np.arange(CAMERA.height)[:, None] + 0.5
    u = np.arange(CAMERA.width)[None, :] + 0.5
    below = (v > CAMERA.cy) & (u > -1.0)
    z = np.where(below, height_m * CAMERA.fy / np.where(below, v - CAMERA.cy, 1.0), np.inf) + 0.0 * u
    # Where the analytic ground point lies inside the grid (a cell of margin), the depth is exact:
    # the top plane is met at (cam_z - top) / yn, up to float32 rounding (rtol 1e-6).
    x_hit = 10.0 + z
    y_hit = -z * (u - CAMERA.cx) / CAMERA.fx
    inside = below & (x_hit < 200.0 - CELL_M) & (np.abs(y_hit) < 100.0 - CELL_M)
    outside = below & ((x_hit > 200.0 + CELL_M) | (np.abs(y_hit) > 100.0 + CELL_M))
    np.testing.assert_allclose(frame.depth_m[inside], z[inside], rtol=1e-6)
    assert (frame.terrain[inside] == Terrain.PAVED).all()
    assert (frame.object_id[inside] == -1).all()
    # The horizon row (centre 240.5 > cy, ground at 640 m) lies beyond the grid's edge: sky.
    sky = ~below | outside
    assert np.isinf(frame.depth_m[sky]).all()
    assert (frame.terrain[sky] == SKY).all()
    assert (frame.object_id[sky] == -1).all()
    assert sky[: int(CAMERA.cy)].all()


def test_wall_across_the_view_has_the_analytic_depth_and_its_labels() -> None:
    world = flat_world(objects=(thing("wall", (185, 175, 160)),))
    add_box(world, (50.0, 51.5), (-20.0, 20.0), 10.0, object_id=0)
    pose = level_camera_pose(10.0, 0.0, 0.0, 1.2)
    frame = Renderer(world, CAMERA).render(pose)

    # The front face is the plane x = 50 m, 40 m ahead: every pixel on it has z-depth 40 m.
    assert frame.depth_m[240, 320] == pytest.approx(40.0, abs=1e-4)
    assert frame.terrain[240, 320] == Terrain.BUILDING
    assert frame.object_id[240, 320] == 0
    wall = frame.object_id == 0
    np.testing.assert_allclose(frame.depth_m[wall], 40.0, atol=1e-4)
    assert (frame.terrain[wall] == Terrain.BUILDING).all()
    # Vertical extent in the centre column: rows whose centre ray is between heights 0 and 10 at 40 m.
    v = np.arange(CAMERA.height) + 0.5
    height_at_wall = 1.2 - (v - CAMERA.cy) / CAMERA.fy * 40.0
    assert np.array_equal(wall[:, 320], (height_at_wall <= 10.0) & (height_at_wall >= 0.0))
    # Horizontal extent: the columns whose centres lie between the projected ends y = +-20 m.
    u_min, u_max = pixel_columns_of(pose, [(50.0, -20.0), (50.0, 20.0)])
    u = np.arange(CAMERA.width) + 0.5
    assert np.array_equal(wall[240], (u > u_min) & (u < u_max))


def test_short_wall_occludes_the_ground_and_the_far_wall_in_order() -> None:
    world = flat_world(objects=(thing("low wall"), thing("tall wall")))
    add_box(world, (50.0, 51.5), (-20.0, 20.0), 1.0, object_id=0)
    add_box(world, (130.0, 131.5), (-50.0, 50.0), 10.0, object_id=1)
    frame = Renderer(world, CAMERA).render(level_camera_pose(10.0, 0.0, 0.0, 2.0))

    column = 320
    labels = frame.object_id[::-1, column] * 1000 + frame.terrain[::-1, column]  # bottom to top
    paved, low, tall, sky = Terrain.PAVED - 1000, 0 + Terrain.BUILDING, 1000 + Terrain.BUILDING, SKY - 1000
    assert runs(labels) == [paved, low, paved, tall, sky]
    # The ground seen over the low wall lies between the wall's shadow (a ray grazing its top at
    # 41.5 m reaches the ground at 2 / (2 - 1) * 41.5 = 83 m) and the tall wall at 120 m.
    behind = (frame.terrain[:, column] == Terrain.PAVED) & (frame.depth_m[:, column] > 40.0)
    assert behind.any()
    assert ((frame.depth_m[behind, column] > 83.0) & (frame.depth_m[behind, column] < 120.0)).all()
    assert frame.depth_m[frame.object_id[:, column] == 1, column] == pytest.approx(120.0, abs=1e-3)
    assert frame.depth_m[frame.object_id[:, column] == 0, column] == pytest.approx(40.0, abs=1e-4)


def test_off_axis_object_covers_the_projected_columns() -> None:
    world = flat_world(objects=(thing("red kiosk"),))
    add_box(world, (40.0, 42.0), (10.0, 12.0), 3.0, object_id=0)
    pose = level_camera_pose(10.0, 0.0, 0.0, 1.2)
    frame = Renderer(world, CAMERA).render(pose)

    u_min, u_max = pixel_columns_of(pose, [(40.0, 10.0), (42.0, 10.0), (40.0, 12.0), (42.0, 12.0)])
    u = np.arange(CAMERA.width) + 0.5
    seen = (frame.object_id == 0).any(axis=0)
    assert np.array_equal(seen, (u > u_min) & (u < u_max))
    red = frame.rgb[frame.object_id == 0].astype(int)
    assert (red[:, 0] > red[:, 1] + 60).all()
    assert (red[:, 0] > red[:, 2] + 60).all()


def test_goal_behind_a_building_is_hidden_and_one_in_the_open_is_seen() -> None:
    world = flat_world(objects=(thing("building"), thing("hidden goal"), thing("open goal")))
    add_box(world, (50.0, 52.0), (-20.0, 20.0), 10.0, object_id=0)
    add_box(world, (80.0, 81.0), (-0.5, 0.5), 2.0, object_id=1)
    add_box(world, (60.0, 61.0), (40.0, 41.0), 2.0, object_id=2)
    pose = level_camera_pose(10.0, 0.0, 0.0, 1.2)
    frame = Renderer(world, CAMERA).render(pose)

    assert not (frame.object_id == 1).any()
    assert (frame.object_id == 2).sum() > 20
    u_min, u_max = pixel_columns_of(pose, [(60.0, 40.0), (61.0, 40.0), (60.0, 41.0), (61.0, 41.0)])
    assert (frame.object_id[:, int(0.5 * (u_min + u_max))] == 2).any()


def test_positive_yaw_turns_left() -> None:
    world = flat_world(objects=(thing("left post"),))
    add_box(world, (9.0, 11.0), (39.0, 41.0), 3.0, object_id=0)
    renderer = Renderer(world, CAMERA)
    ahead = renderer.render(level_camera_pose(10.0, 0.0, 0.0, 1.2))
    left = renderer.render(level_camera_pose(10.0, 0.0, math.pi / 2, 1.2))
    right = renderer.render(level_camera_pose(10.0, 0.0, -math.pi / 2, 1.2))
    assert not (ahead.object_id == 0).any()
    assert not (right.object_id == 0).any()
    assert (left.object_id[:, 319:321] == 0).any(axis=0).all()
    # Looking 0.3 rad to the right of the post, it appears 0.3 rad left of the centre.
    turned = renderer.render(level_camera_pose(10.0, 0.0, math.pi / 2 - 0.3, 1.2))
    expected_u = CAMERA.column_of_relative_angle(0.3)
    columns = np.flatnonzero((turned.object_id == 0).any(axis=0))
    assert columns.min() < expected_u < columns.max() + 1
    assert expected_u < CAMERA.cx


def test_camera_outside_the_grid_sees_it_from_outside() -> None:
    world = flat_world(objects=(thing("wall"),))
    add_box(world, (50.0, 51.5), (-20.0, 20.0), 10.0, object_id=0)
    frame = Renderer(world, CAMERA).render(level_camera_pose(-20.0, 0.0, 0.0, 1.2))
    assert frame.depth_m[240, 320] == pytest.approx(70.0, abs=1e-4)
    assert frame.object_id[240, 320] == 0
    # The ground is solid below its top: the rays that would meet the ground before the grid's west
    # edge (20 m ahead) see the grid's side face there; above the wall, sky.
    assert frame.depth_m[-1, 320] == pytest.approx(20.0, abs=1e-4)
    assert frame.terrain[-1, 320] == Terrain.PAVED
    assert frame.terrain[0, 320] == SKY


def test_nothing_beyond_the_range_is_rendered() -> None:
    world = flat_world(objects=(thing("wall"),))
    add_box(world, (50.0, 51.5), (-20.0, 20.0), 10.0, object_id=0)
    pose = level_camera_pose(10.0, 0.0, 0.0, 1.2)
    near = Renderer(world, CAMERA, max_range_m=30.0).render(pose)
    assert not (near.terrain == Terrain.BUILDING).any()
    finite = np.isfinite(near.depth_m)
    u = np.arange(CAMERA.width)[None, :] + 0.5
    cos_alpha = np.cos(np.arctan((CAMERA.cx - u) / CAMERA.fx))
    horizontal_m = np.where(finite, near.depth_m, 0.0) / cos_alpha
    assert horizontal_m.max() <= 30.0 + 1e-4
    assert horizontal_m.max() > 29.0  # the ground is drawn right up to the range
    far = Renderer(world, CAMERA, max_range_m=45.0).render(pose)
    assert (far.object_id == 0).any()


# -- brute-force reference --------------------------------------------------------------------------


def reference_render(
    world: World, camera: PinholeCamera, world_from_cam: np.ndarray, max_range_m: float, step_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Depth and terrain by sampling every pixel's ray every ``step_m`` of horizontal distance."""
    x0, y0, z0 = world_from_cam[:3, 3]
    yaw = math.atan2(world_from_cam[1, 2], world_from_cam[0, 2])
    alpha = np.arctan((camera.cx - (np.arange(camera.width) + 0.5)) / camera.fx)
    yn = (np.arange(camera.height) + 0.5 - camera.cy) / camera.fy
    r = np.arange(1, int(max_range_m / step_m) + 1) * step_m
    depth = np.full((camera.height, camera.width), np.inf)
    terrain = np.full((camera.height, camera.width), SKY, dtype=np.uint8)
    for u in range(camera.width):
        cols = np.floor((x0 + r * math.cos(yaw + alpha[u]) - world.origin_m[0]) / world.cell_m).astype(int)
        rows = np.floor((y0 + r * math.sin(yaw + alpha[u]) - world.origin_m[1]) / world.cell_m).astype(int)
        inside = (rows >= 0) & (rows < world.shape[0]) & (cols >= 0) & (cols < world.shape[1])
        rows, cols, r_in = rows[inside], cols[inside], r[inside]
        ray_z = z0 - yn[:, None] * r_in[None, :] * math.cos(alpha[u])
        hit = ray_z <= world.top_m[rows, cols][None, :]
        first = np.argmax(hit, axis=1)
        some = hit.any(axis=1)
        depth[some, u] = r_in[first[some]] * math.cos(alpha[u])
        terrain[some, u] = world.terrain[rows[first[some]], cols[first[some]]]
    return depth, terrain


def test_agrees_with_a_brute_force_ray_sampler_on_a_random_world() -> None:
    rng = np.random.default_rng(7)
    world = flat_world(n_cells=120)  # 60 m, x in [0, 60), y in [-100, -40)
    classes = rng.choice([Terrain.GRASS, Terrain.DIRT, Terrain.PAVED], size=world.shape)
    world.terrain[:] = classes
    world.top_m[:] = rng.uniform(0.0, 0.2, size=world.shape)
    for _ in range(40):
        x, y = rng.uniform(5.0, 55.0), rng.uniform(-95.0, -45.0)
        w, h = rng.integers(1, 8, size=2) * CELL_M
        kind = rng.choice([Terrain.BUILDING, Terrain.TREE, Terrain.BUSH])
        add_box(world, (round(x), round(x) + w), (round(y), round(y) + h), rng.uniform(0.5, 8.0), kind)
    camera = PinholeCamera.from_hfov(96, 72, math.radians(90.0))
    pose = level_camera_pose(30.0, -70.0, 0.7, 1.5)
    frame = Renderer(world, camera, max_range_m=40.0).render(pose)
    step_m = 0.01
    depth, terrain = reference_render(world, camera, pose, 40.0, step_m)
    agree = frame.terrain == terrain
    assert agree.mean() > 0.99  # disagreements: pixel rays within a sampling step of an edge
    both = agree & np.isfinite(depth)
    assert np.isinf(frame.depth_m[agree & ~np.isfinite(depth)]).all()
    error = frame.depth_m[both] - depth[both]
    # The sampler's hit is at most one step late; on a top face, a late sample is still inside.
    assert (error <= 1e-4).all()
    assert np.mean(error >= -step_m - 1e-4) > 0.99


# -- colour -----------------------------------------------------------------------------------------


def test_colours_are_readable_by_class() -> None:
    world = flat_world(objects=(thing("red car", (200, 30, 30)),))
    add_box(world, (14.0, 18.0), (-10.0, 10.0), 0.0, Terrain.GRASS)
    add_box(world, (18.0, 22.0), (-10.0, 10.0), 0.0, Terrain.WATER)
    add_box(world, (30.0, 32.0), (-1.0, 1.0), 1.5, Terrain.BUILDING, object_id=0)
    frame = Renderer(world, CAMERA).render(level_camera_pose(10.0, 0.0, 0.0, 1.2))
    rgb = frame.rgb.astype(int)

    def mean_colour(mask: np.ndarray) -> np.ndarray:
        assert mask.sum() > 50
        return rgb[mask].mean(axis=0)

    paved = mean_colour(frame.terrain == Terrain.PAVED)
    assert np.ptp(paved) < 15  # grey
    grass = mean_colour(frame.terrain == Terrain.GRASS)
    assert grass[1] > grass[0] + 30 and grass[1] > grass[2] + 30
    water = mean_colour(frame.terrain == Terrain.WATER)
    assert water[2] > water[0] + 50 and water[2] > water[1] + 30
    car = mean_colour(frame.object_id == 0)
    assert car[0] > car[1] + 100 and car[0] > car[2] + 100
    zenith, horizon = rgb[0, 50], rgb[239, 50]
    assert zenith[2] > zenith[0] + 60  # blue sky
    assert horizon.sum() > zenith.sum()  # paler towards the horizon
    # The per-cell texture varies the brightness of one class a little (at most +-8 %).
    assert 0 < np.std(rgb[frame.terrain == Terrain.GRASS][:, 1]) < 0.08 * grass[1]


def test_vertical_faces_are_shaded_by_orientation() -> None:
    world = flat_world(objects=(thing("block", (180, 180, 180)),))
    add_box(world, (40.0, 50.0), (20.0, 30.0), 6.0, object_id=0)
    pose = level_camera_pose(10.0, 0.0, math.atan2(25.0, 35.0), 1.2)
    frame = Renderer(world, CAMERA).render(pose)
    # The west face (normal along x, at y in [20, 30]) is left of the south-west corner in the image,
    # the south face (normal along y) right of it.
    corner_u, _ = pixel_columns_of(pose, [(40.0, 20.0)])
    row = 240
    on_block = frame.object_id[row] == 0
    u = np.arange(CAMERA.width)
    west = frame.rgb[row, on_block & (u < corner_u - 2)].astype(float).mean()
    south = frame.rgb[row, on_block & (u > corner_u + 2)].astype(float).mean()
    assert west / south == pytest.approx(FACE_SHADE_X / FACE_SHADE_Y, rel=0.08)


# -- validation and determinism ---------------------------------------------------------------------


def rotated(world_from_cam: np.ndarray, axis_in_cam: int, angle_rad: float) -> np.ndarray:
    """The pose turned about one of its own optical axes (0: x, pitch; 2: z, roll)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    rotation = np.eye(3)
    i, j = [k for k in range(3) if k != axis_in_cam]
    rotation[i, i], rotation[i, j], rotation[j, i], rotation[j, j] = c, -s, s, c
    pose = world_from_cam.copy()
    pose[:3, :3] = pose[:3, :3] @ rotation
    return pose


def test_rejects_cameras_that_are_not_level_and_bad_poses() -> None:
    renderer = Renderer(flat_world(n_cells=40), PinholeCamera.from_hfov(32, 24, math.radians(90.0)))
    level = level_camera_pose(5.0, -95.0, 0.3, 1.0)
    with pytest.raises(ValueError, match="pitched by 5 deg"):
        renderer.render(rotated(level, 0, math.radians(5.0)))
    with pytest.raises(ValueError, match=r"pitched by -2 deg \(\+ = up\)"):
        renderer.render(rotated(level, 0, math.radians(-2.0)))
    with pytest.raises(ValueError, match="rolled by -3 deg"):
        renderer.render(rotated(level, 2, math.radians(-3.0)))
    with pytest.raises(ValueError, match="rolled by 180 deg"):
        renderer.render(rotated(level, 2, math.pi))
    with pytest.raises(ValueError, match="level camera"):
        renderer.render(np.eye(4))  # optical axis straight up
    bad = level.copy()
    bad[0, 3] = math.nan
    with pytest.raises(ValueError, match="world_from_cam must be finite"):
        renderer.render(bad)
    with pytest.raises(ValueError, match="4x4"):
        renderer.render(np.eye(3))
    renderer.render(rotated(level, 0, 1e-8))  # within the level tolerance


def test_rejects_bad_construction() -> None:
    world = flat_world(n_cells=40)
    with pytest.raises(ValueError, match="max_range_m"):
        Renderer(world, CAMERA, max_range_m=0.0)
    with pytest.raises(ValueError, match="max_range_m"):
        Renderer(world, CAMERA, max_range_m=math.inf)
    with pytest.raises(ValueError, match="threads"):
        Renderer(world, CAMERA, threads=0)
    with pytest.raises(TypeError, match="PinholeCamera"):
        Renderer(world, (640, 480))  # type: ignore[arg-type]
    world.object_id[0, 0] = 3
    with pytest.raises(ValueError, match=r"object_id must be in \[-1, 0\)"):
        Renderer(world, CAMERA)


def test_renders_are_deterministic_and_frames_are_fresh_arrays() -> None:
    world = flat_world(objects=(thing("wall"),))
    add_box(world, (50.0, 51.5), (-20.0, 20.0), 10.0, object_id=0)
    add_box(world, (30.0, 35.0), (5.0, 9.0), 4.0, Terrain.TREE)
    pose = level_camera_pose(12.3, -4.5, 0.21, 1.1)
    renderer = Renderer(world, CAMERA)
    first, second = renderer.render(pose), renderer.render(pose)
    other = Renderer(world, CAMERA).render(pose)
    threads_before = numba.get_num_threads()
    serial = Renderer(world, CAMERA, threads=1).render(pose)
    assert numba.get_num_threads() == threads_before  # restored after the render
    for name in ("rgb", "depth_m", "terrain", "object_id"):
        assert np.array_equal(getattr(first, name), getattr(second, name))
        assert np.array_equal(getattr(first, name), getattr(other, name))
        assert np.array_equal(getattr(first, name), getattr(serial, name))
        assert not np.shares_memory(getattr(first, name), getattr(second, name))
    assert isinstance(first, Frame)
    assert first.rgb.shape == (480, 640, 3) and first.rgb.dtype == np.uint8
    assert first.depth_m.dtype == np.float32 and first.terrain.dtype == np.uint8
    assert first.object_id.dtype == np.int32


# -- the kernel against the reference copy below, on the real scenes ------------------------------

EYE_M = 0.8  # the camera's height above the cell it stands on


def eye_pose(world: World, xy: tuple[float, float], yaw_rad: float) -> np.ndarray:
    """A level camera EYE_M above the top of the cell at ``xy`` (inside the grid) or the ground at 0.

    ``xy`` is moved off the cell lattice by (0.137, 0.291) m: from a cell corner, rays at rational
    slopes pass exactly through further corners, where two exact kernels may break the tie between
    the two cells differently, by rounding (both are right; a robot's pose is never on the lattice)."""
    xy = (xy[0] + 0.137, xy[1] + 0.291)
    col, row = (int((v - o) // world.cell_m) for v, o in zip(xy, world.origin_m, strict=True))
    inside = 0 <= row < world.shape[0] and 0 <= col < world.shape[1]
    return level_camera_pose(*xy, yaw_rad, (float(world.top_m[row, col]) if inside else 0.0) + EYE_M)


def facing(world: World, xy: tuple[float, float], target: tuple[float, float]) -> np.ndarray:
    return eye_pose(world, xy, math.atan2(target[1] - xy[1], target[0] - xy[0]))


def open_spot_near(world: World, target: tuple[float, float], distance_m: float) -> tuple[float, float]:
    """A point ``distance_m`` from ``target`` on bare ground (no column, no object, not water)."""
    for angle in np.linspace(0.0, 2.0 * math.pi, 72, endpoint=False):
        x, y = target[0] + distance_m * math.cos(angle), target[1] + distance_m * math.sin(angle)
        col, row = int(x / world.cell_m), int(y / world.cell_m)
        if not (0 <= row < world.shape[0] and 0 <= col < world.shape[1]):
            continue
        bare = world.top_m[row, col] - world.ground_m[row, col] < 0.05 and world.object_id[row, col] < 0
        if bare and world.terrain[row, col] != Terrain.WATER:
            return x, y
    raise AssertionError(f"no open ground {distance_m} m from {target}")


def far_view(world: World, xy: tuple[float, float]) -> np.ndarray:
    """The pose at ``xy`` whose centre ray stays above every top for the longest (sampled every 1 m)."""
    pose = eye_pose(world, xy, 0.0)
    best, best_yaw = -1.0, 0.0
    for yaw in np.linspace(0.0, 2.0 * math.pi, 144, endpoint=False):
        r = np.arange(1.0, 1200.0)
        x, y = pose[0, 3] + r * math.cos(yaw), pose[1, 3] + r * math.sin(yaw)
        inside = (x > 0) & (y > 0) & (x < world.size_m[0]) & (y < world.size_m[1])
        tops = world.top_m[(y[inside] / world.cell_m).astype(int), (x[inside] / world.cell_m).astype(int)]
        blocked = np.nonzero(tops >= pose[2, 3])[0]
        clear = r[blocked[0]] if blocked.size else r[inside].max(initial=0.0)
        if clear > best:
            best, best_yaw = clear, yaw
    return eye_pose(world, xy, best_yaw)


def scene_poses(world: World) -> dict[str, np.ndarray]:
    """Named poses: at a building or solid landmark, water, a far view, at and outside the map edge."""
    size = world.size_m[0]
    ids, counts = np.unique(world.object_id[world.object_id >= 0], return_counts=True)
    solid = ids[np.argmax(np.where(counts < 5000, counts, 0))]  # the largest, short of the map's fence
    rows, cols = np.nonzero(world.object_id == solid)
    bx, by = (float(np.mean(cols)) + 0.5) * world.cell_m, (float(np.mean(rows)) + 0.5) * world.cell_m
    rows, cols = np.nonzero(world.terrain == Terrain.WATER)
    water = (float(np.median(cols)) * world.cell_m, float(np.median(rows)) * world.cell_m)
    return {
        "building": facing(world, open_spot_near(world, (bx, by), 20.0), (bx, by)),
        "water": facing(world, (water[0] - 40.0, water[1] + 15.0), water),
        "horizon": far_view(world, open_spot_near(world, (0.5 * size, 0.5 * size), 10.0)),
        "horizon_diagonal": eye_pose(world, (0.1 * size, 0.1 * size), math.pi / 4),
        "edge_outwards": eye_pose(world, (size - 3.0, 0.4 * size), 0.1),
        "edge_along": eye_pose(world, (0.6 * size, 2.0), math.pi - 0.02),
        "outside": level_camera_pose(-30.0, 0.3 * size + 0.291, -0.2, 2.0),
    }


@pytest.fixture(scope="module", params=["wild", "suburban"])
def scene(request: pytest.FixtureRequest) -> World:
    return load_scene(request.param, 0)


LABEL_DIGESTS = {
    "wild": "41fb626c1ff7dd7822ad29c7af9adaf3c780324ad02c117d12313dd7ab1ae8bd",
    "suburban": "4a0dde46fd1a688905c88f31fe587d8c22d01fc6bd77872500286235a588e1e2",
}
"""sha256 of the terrain, object and sky labels of every ``scene_poses`` view at 160x120 and
640x480, pinned when the kernel was last changed: a faster kernel must render the same labels."""


def label_digest(frames: list[Frame]) -> str:
    digest = hashlib.sha256()
    for frame in frames:
        for array in (frame.terrain, frame.object_id, np.isinf(frame.depth_m)):
            digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


def test_labels_are_pinned_on_both_scenes(scene: World) -> None:
    renderer = Renderer(scene, CAMERA, max_range_m=1200.0, threads=1)
    small = Renderer(scene, PinholeCamera.from_hfov(160, 120, math.radians(90.0)), max_range_m=1200.0)
    seen, frames = {}, []
    for name, pose in scene_poses(scene).items():
        frames += [small.render(pose), renderer.render(pose)]
        seen[name] = frames[-1]
    assert label_digest(frames) == LABEL_DIGESTS[scene.name]
    # The poses show what they are named for (so the digest covers it).
    assert (seen["building"].object_id >= 0).sum() > 500
    assert (seen["water"].terrain == Terrain.WATER).mean() > 0.01
    far = seen["horizon"].depth_m
    assert np.isfinite(far).any() and far[np.isfinite(far)].max() > 200.0  # v5 Wild: 263 m
    outside = seen["outside"]
    assert ((outside.terrain != SKY) & (outside.depth_m > 25.0)).any()


def test_a_render_without_colour_has_the_same_depth_and_labels(scene: World) -> None:
    renderer = Renderer(scene, CAMERA, max_range_m=1200.0, threads=1)
    for pose in scene_poses(scene).values():
        colour, plain = renderer.render(pose), renderer.render(pose, rgb=False)
        assert colour.rgb is not None and plain.rgb is None
        for name in ("depth_m", "terrain", "object_id"):
            assert np.array_equal(getattr(colour, name), getattr(plain, name))
    with pytest.raises(TypeError, match="rgb must be a bool"):
        renderer.render(level_camera_pose(10.0, 10.0, 0.0, 1.0), rgb=1)


# -- run frames ----------------------------------------------------------------------------------


def test_a_run_frame_has_the_pixels_of_a_label_render(scene: World) -> None:
    """``render_runs`` is the same march: its pixel arrays are ``render(rgb=False)``'s, bit for bit,
    and its runs tile every column below the sky exactly once, front (bottom) to back (top)."""
    renderer = Renderer(scene, CAMERA, max_range_m=1200.0, threads=1)
    parallel = Renderer(scene, CAMERA, max_range_m=1200.0)  # numba's threads (both cores here)
    merged = 0
    for pose in scene_poses(scene).values():
        pixels, runs = renderer.render(pose, rgb=False), renderer.render_runs(pose)
        assert isinstance(runs, RunFrame) and runs.rgb is None
        for name in ("depth_m", "terrain", "object_id"):
            assert np.array_equal(getattr(pixels, name), getattr(runs, name)), name
        for u in range(CAMERA.width):
            v0 = runs.v0[runs.first[u] : runs.end[u]]
            v1 = runs.v1[runs.first[u] : runs.end[u]]
            assert np.all(v1 > v0)
            if v0.size:
                assert v1[0] == CAMERA.height and v0[-1] == runs.sky_rows[u]
                assert np.array_equal(v1[1:], v0[:-1])  # contiguous, front to back
            else:
                assert runs.sky_rows[u] == CAMERA.height
        merged += int(np.sum(runs.v1 - runs.v0 > 1))
        threaded = parallel.render_runs(pose)  # columns in parallel, each in its own buffer stretch
        assert np.array_equal(threaded.end - threaded.first, runs.end - runs.first)
        for name in ("depth_m", "terrain", "object_id"):
            assert np.array_equal(getattr(threaded, name), getattr(runs, name)), name
        assert runs.n_runs < np.count_nonzero(pixels.terrain != SKY) or runs.n_runs == 0
    assert merged > 0


def test_a_run_frame_keeps_its_data_while_it_or_any_of_its_arrays_lives() -> None:
    """Run buffers are reused only when no frame and no array of one refers to them any more."""
    scene = load_scene("suburban", 0)
    renderer = Renderer(scene, CAMERA, max_range_m=300.0, threads=1)
    poses = list(scene_poses(scene).values())
    first = renderer.render_runs(poses[0])
    kept_depth, kept_drop = first.depth_m.copy(), first.drop[first.first[0] : first.end[0]].copy()
    drop_view = first.drop
    del first
    others = [renderer.render_runs(pose) for pose in poses[1:4]]  # more frames, one kept alive
    assert not any(np.shares_memory(frame.drop, drop_view) for frame in others)
    assert np.array_equal(drop_view[: kept_drop.size], kept_drop)
    del drop_view, others
    again = renderer.render_runs(poses[0])  # every buffer free: reused, and rendered afresh
    assert np.array_equal(again.depth_m, kept_depth)
    assert len(renderer._pool) <= 4


def test_skipping_blocks_that_cannot_fill_a_row_changes_no_pixel(scene: World) -> None:
    """The block bound is exact: a renderer that tests every cell (no block ever skipped) renders
    the same frames, pixels and runs, bit for bit."""
    fast = Renderer(scene, CAMERA, max_range_m=1200.0, threads=1)
    every_cell = Renderer(scene, CAMERA, max_range_m=1200.0, threads=1)
    grid = every_cell._grid
    every_cell._grid = grid._replace(block_top_m=np.full_like(grid.block_top_m, np.inf))
    for pose in scene_poses(scene).values():
        a, b = fast.render(pose), every_cell.render(pose)
        for name in ("rgb", "depth_m", "terrain", "object_id"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
        ra, rb = fast.render_runs(pose), every_cell.render_runs(pose)
        assert np.array_equal(ra.end - ra.first, rb.end - rb.first)
        for name in ("v0", "v1", "run_terrain", "run_object", "depth_face", "drop"):
            x, y = getattr(ra, name), getattr(rb, name)
            for u in range(0, CAMERA.width, 7):
                assert np.array_equal(x[ra.first[u] : ra.end[u]], y[rb.first[u] : rb.end[u]]), name
