"""Ground-truth goal visibility: within the field of view and range, and not fully occluded.

The metrics mark every step cue-available or cue-free by this test (paper Sec. IV-A), and success
needs the goal visible at the end. Occlusion is a line-of-sight test through the 2.5D grid from the
camera to a few points of the goal object (its centre and the points a quarter of its height above
and below); the goal is visible when any of them is unoccluded. Cells of the goal object itself never
occlude it. It costs a few tens of microseconds, so it runs at every guidance step.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from taric.geometry import PinholeCamera, invert_pose, transform_points
from taric.sim.world import World

__all__ = ["goal_in_view", "goal_visible", "line_of_sight"]

_STEP_M = 0.25


def line_of_sight(
    world: World, from_xyz: NDArray[np.float64], to_xyz: NDArray[np.float64], ignore_object: int = -1
) -> bool:
    """Whether the straight segment between two world points clears every solid column.

    A sample point is blocked when it lies inside a cell's column (below ``top_m``) that is not
    ``ignore_object``; samples every quarter metre (half a cell), excluding the last metre at the
    target's end so that the target's own footing does not occlude it.
    """
    start, end = np.asarray(from_xyz, dtype=np.float64), np.asarray(to_xyz, dtype=np.float64)
    length = float(np.linalg.norm(end[:2] - start[:2]))
    if length < 1e-6:
        return True
    n = max(2, int(length / _STEP_M))
    t = np.linspace(0.0, 1.0, n)[1:]
    t = t[t * length <= length - 1.0]
    points = start + t[:, None] * (end - start)
    rows, cols = world.cell_of(points[:, :2])
    inside = (rows >= 0) & (rows < world.shape[0]) & (cols >= 0) & (cols < world.shape[1])
    rows, cols, z = rows[inside], cols[inside], points[inside, 2]
    blocked = z < world.top_m[rows, cols]
    if ignore_object >= 0:
        blocked &= world.object_id[rows, cols] != ignore_object
    return not bool(blocked.any())


def goal_in_view(
    camera: PinholeCamera,
    world_from_cam: NDArray[np.float64],
    goal_xyz: NDArray[np.float64],
    max_range_m: float,
) -> bool:
    """Whether the goal point projects inside the image, in front of the camera, within range."""
    point_in_cam = transform_points(invert_pose(world_from_cam), np.asarray(goal_xyz, dtype=np.float64))
    if not (point_in_cam[2] > 0.0 and float(np.linalg.norm(point_in_cam)) <= max_range_m):
        return False
    pixel, _ = camera.project(point_in_cam)
    return bool(0.0 <= pixel[0] < camera.width and 0.0 <= pixel[1] < camera.height)


def goal_visible(
    world: World,
    goal_index: int,
    world_from_cam: NDArray[np.float64],
    camera: PinholeCamera | None = None,
    *,
    max_range_m: float = 500.0,
    require_view: bool = True,
) -> bool:
    """Ground-truth visibility of ``world.objects[goal_index]`` from a camera pose.

    ``require_view=False`` drops the field-of-view test (for "visible without full occlusion" at
    the end of an episode, whatever the robot faces).
    """
    if not 0 <= goal_index < len(world.objects):
        raise ValueError(f"goal_index must be in [0, {len(world.objects)}), actual value: {goal_index}")
    goal = world.objects[goal_index]
    centre = np.asarray(goal.position_m, dtype=np.float64)
    origin = np.asarray(world_from_cam, dtype=np.float64)[:3, 3]
    if math.dist(origin[:2], centre[:2]) > max_range_m:
        return False
    if require_view:
        if camera is None:
            raise ValueError("camera is required when require_view is True")
        if not goal_in_view(camera, world_from_cam, centre, max_range_m):
            return False
    rows, cols = world.cell_of(centre[:2])
    inside = 0 <= rows < world.shape[0] and 0 <= cols < world.shape[1]
    height = float(world.top_m[rows, cols] - world.ground_m[rows, cols]) if inside else 0.0
    offsets = (0.0, 0.25 * height, -0.25 * height)
    return any(
        line_of_sight(world, origin, centre + np.array([0.0, 0.0, dz]), ignore_object=goal_index)
        for dz in offsets
    )
