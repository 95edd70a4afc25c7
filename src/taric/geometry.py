"""Camera model, frames and poses (REP-103).

World: x east, y north, z up. Base: x forward, y left, z up. Camera optical: z forward, x right,
y down. Yaw is counter-clockwise from +x in radians. A pose is a 4x4 homogeneous matrix named
``parent_from_child``; ``parent_from_child @ p_in_child = p_in_parent``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BASE_FROM_OPTICAL",
    "PinholeCamera",
    "camera_yaw",
    "check_pose",
    "forward_camera_pose",
    "invert_pose",
    "make_pose",
    "pose_from_xy_yaw",
    "relative_to_camera",
    "transform_points",
    "wrap_angle",
    "yaw_of",
    "yaw_to_rotation",
]

#: Rotation of the camera optical frame in a base-aligned body frame (z forward = base x,
#: x right = base -y, y down = base -z): columns are the optical axes expressed in the base.
BASE_FROM_OPTICAL: NDArray[np.float64] = np.array(
    [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], dtype=np.float64
)
BASE_FROM_OPTICAL.setflags(write=False)

_ROTATION_TOL = 1e-6
_TWO_PI = 2.0 * math.pi


@overload
def wrap_angle(angle_rad: float) -> float: ...
@overload
def wrap_angle(angle_rad: ArrayLike) -> NDArray[np.float64] | float: ...
def wrap_angle(angle_rad: ArrayLike) -> NDArray[np.float64] | float:
    """Wrap angles to [-pi, pi)."""
    if type(angle_rad) is float:  # one Python float: float ``%`` is numpy's remainder, the same float
        return (angle_rad + math.pi) % _TWO_PI - math.pi
    wrapped = (np.asarray(angle_rad, dtype=np.float64) + math.pi) % _TWO_PI - math.pi
    return float(wrapped) if wrapped.ndim == 0 else wrapped


def check_pose(pose: ArrayLike, name: str = "pose") -> NDArray[np.float64]:
    """Validate a 4x4 rigid transform and return it as float64.

    Raises ValueError naming ``name`` for a wrong shape, non-finite entries, a non-rotation block
    (not orthonormal or det != +1) or a bottom row other than (0, 0, 0, 1).
    """
    matrix = np.asarray(pose, dtype=np.float64)
    if matrix.shape != (4, 4):
        raise ValueError(f"{name} must be a 4x4 matrix, actual shape: {matrix.shape}")
    # in Python floats: ~3x faster than numpy on 16 numbers, and poses are checked ~10 times a
    # perception update
    rows = matrix.tolist()
    if not all(math.isfinite(value) for row in rows for value in row):
        raise ValueError(f"{name} must be finite, actual value:\n{matrix}")
    (a0, a1, a2, _), (b0, b1, b2, _), (c0, c1, c2, _), bottom = rows
    gram_error = max(  # |R^T R - I|, entry by entry: the columns' norms and dot products
        abs(a0 * a0 + b0 * b0 + c0 * c0 - 1.0),
        abs(a1 * a1 + b1 * b1 + c1 * c1 - 1.0),
        abs(a2 * a2 + b2 * b2 + c2 * c2 - 1.0),
        abs(a0 * a1 + b0 * b1 + c0 * c1),
        abs(a0 * a2 + b0 * b2 + c0 * c2),
        abs(a1 * a2 + b1 * b2 + c1 * c2),
    )
    determinant = (a1 * b2 - a2 * b1) * c0 + (a2 * b0 - a0 * b2) * c1 + (a0 * b1 - a1 * b0) * c2
    if gram_error > _ROTATION_TOL or determinant < 0.0:
        rotation = matrix[:3, :3]
        raise ValueError(f"{name} must have a rotation block (orthonormal, det +1), actual:\n{rotation}")
    if bottom != [0.0, 0.0, 0.0, 1.0]:
        raise ValueError(f"{name} bottom row must be (0, 0, 0, 1), actual value: {matrix[3]}")
    return matrix


def make_pose(rotation: ArrayLike, translation: ArrayLike) -> NDArray[np.float64]:
    """``parent_from_child`` from a 3x3 rotation and a 3-vector translation (validated)."""
    pose = np.eye(4)
    pose[:3, :3] = np.asarray(rotation, dtype=np.float64)
    pose[:3, 3] = np.asarray(translation, dtype=np.float64).reshape(3)
    return check_pose(pose, "pose")


def invert_pose(parent_from_child: ArrayLike) -> NDArray[np.float64]:
    """``child_from_parent`` of a rigid transform (exact: R^T, -R^T t)."""
    pose = np.asarray(parent_from_child, dtype=np.float64)
    inverse = np.eye(4)
    inverse[:3, :3] = pose[:3, :3].T
    inverse[:3, 3] = -pose[:3, :3].T @ pose[:3, 3]
    return inverse


def transform_points(parent_from_child: ArrayLike, points_in_child: ArrayLike) -> NDArray[np.float64]:
    """Apply a 4x4 pose to points of shape (3,) or (N, 3)."""
    pose = np.asarray(parent_from_child, dtype=np.float64)
    points = np.asarray(points_in_child, dtype=np.float64)
    return points @ pose[:3, :3].T + pose[:3, 3]


def yaw_to_rotation(yaw_rad: float) -> NDArray[np.float64]:
    """Rotation about +z by ``yaw_rad`` (counter-clockwise)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pose_from_xy_yaw(x_m: float, y_m: float, yaw_rad: float, z_m: float = 0.0) -> NDArray[np.float64]:
    """A planar ``world_from_base`` pose."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array(
        [[c, -s, 0.0, float(x_m)], [s, c, 0.0, float(y_m)], [0.0, 0.0, 1.0, float(z_m)], [0.0, 0.0, 0.0, 1.0]]
    )


def yaw_of(parent_from_child: ArrayLike) -> float:
    """Yaw of the child's +x axis in the parent (for a base frame: the robot's heading)."""
    pose = np.asarray(parent_from_child, dtype=np.float64)
    return math.atan2(pose[1, 0], pose[0, 0])


def camera_yaw(world_from_cam: ArrayLike) -> float:
    """World yaw of the optical axis (+z of the optical frame) projected on the ground plane.

    Raises ValueError when the camera looks straight up or down (no defined yaw).
    """
    pose = np.asarray(world_from_cam, dtype=np.float64)
    forward_x, forward_y = pose[0, 2], pose[1, 2]
    if math.hypot(forward_x, forward_y) < 1e-9:
        raise ValueError("camera optical axis is vertical; its yaw is undefined")
    return math.atan2(forward_y, forward_x)


@dataclass(frozen=True)
class PinholeCamera:
    """Ideal pinhole camera in the optical frame (z forward, x right, y down), pixels (u, v)."""

    width: int
    """Image width in pixels."""
    height: int
    """Image height in pixels."""
    fx: float
    """Focal length along u, pixels."""
    fy: float
    """Focal length along v, pixels."""
    cx: float
    """Principal point u, pixels."""
    cy: float
    """Principal point v, pixels."""

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be a positive int, actual value: {value!r}")
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, actual value: {value!r}")
        for name in ("cx", "cy"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, actual value: {getattr(self, name)!r}")

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_rad: float) -> PinholeCamera:
        """Square pixels, principal point at the image centre, the given horizontal FOV."""
        if not (0.0 < hfov_rad < math.pi):
            raise ValueError(f"hfov_rad must be in (0, pi), actual value: {hfov_rad}")
        focal = (width / 2.0) / math.tan(hfov_rad / 2.0)
        return cls(width=width, height=height, fx=focal, fy=focal, cx=width / 2.0, cy=height / 2.0)

    @property
    def hfov_rad(self) -> float:
        """Horizontal field of view spanned by the image's left and right edges."""
        return math.atan(self.cx / self.fx) + math.atan((self.width - self.cx) / self.fx)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return (self.width, self.height)

    def project(self, points_in_cam: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Project (N, 3) or (3,) points; returns pixels (N, 2) and a mask of points in front (z > 0).

        Pixels of points behind the camera are NaN.
        """
        points = _as_rows(points_in_cam, 3, "points_in_cam")
        z = points[:, 2]
        in_front = z > 1e-9
        safe_z = np.where(in_front, z, np.nan)
        pixels = np.empty((points.shape[0], 2))
        pixels[:, 0] = self.fx * points[:, 0] / safe_z + self.cx
        pixels[:, 1] = self.fy * points[:, 1] / safe_z + self.cy
        if np.ndim(points_in_cam) == 1:
            return pixels[0], in_front[0]
        return pixels, in_front

    def pixel_to_ray(self, pixels: ArrayLike) -> NDArray[np.float64]:
        """Unit rays in the optical frame through (N, 2) or (2,) pixel coordinates (u, v)."""
        uv = _as_rows(pixels, 2, "pixels")
        rays = np.empty((uv.shape[0], 3))
        rays[:, 0] = (uv[:, 0] - self.cx) / self.fx
        rays[:, 1] = (uv[:, 1] - self.cy) / self.fy
        rays[:, 2] = 1.0
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        return rays[0] if np.ndim(pixels) == 1 else rays

    def relative_angle_of_pixel_column(self, u: ArrayLike) -> NDArray[np.float64] | float:
        """Horizontal angle of pixel column(s) u from the optical axis, positive = left."""
        angle = np.arctan2(-(np.asarray(u, dtype=np.float64) - self.cx), self.fx)
        return float(angle) if angle.ndim == 0 else angle

    def column_of_relative_angle(self, angle_rad: ArrayLike) -> NDArray[np.float64] | float:
        """Pixel column u seen at a horizontal angle from the optical axis (positive = left)."""
        u = self.cx - self.fx * np.tan(np.asarray(angle_rad, dtype=np.float64))
        return float(u) if u.ndim == 0 else u

    def scaled(self, width: int, height: int) -> PinholeCamera:
        """The same camera resampled to another image size (intrinsics scale per axis)."""
        sx, sy = width / self.width, height / self.height
        return PinholeCamera(
            width=width, height=height, fx=self.fx * sx, fy=self.fy * sy, cx=self.cx * sx, cy=self.cy * sy
        )


def _as_rows(values: ArrayLike, n_cols: int, name: str) -> NDArray[np.float64]:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != n_cols:
        raise ValueError(
            f"{name} must have shape ({n_cols},) or (N, {n_cols}), actual shape: {np.shape(values)}"
        )
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, actual value: {array}")
    return array


def forward_camera_pose(world_from_base: ArrayLike, height_m: float) -> NDArray[np.float64]:
    """``world_from_cam`` of a level, forward-looking camera ``height_m`` above the base origin."""
    return np.asarray(world_from_base, dtype=np.float64) @ _base_from_cam(float(height_m))


@functools.lru_cache(maxsize=16)
def _base_from_cam(height_m: float) -> NDArray[np.float64]:
    """``base_from_cam`` of ``forward_camera_pose`` (read-only: shared by every call)."""
    pose = np.eye(4)
    pose[:3, :3] = BASE_FROM_OPTICAL
    pose[2, 3] = height_m
    pose.setflags(write=False)
    return pose


def relative_to_camera(yaw_rad: float, world_from_cam: ArrayLike) -> float:
    """A world yaw expressed relative to the camera's forward axis, positive = left, in [-pi, pi)."""
    return float(wrap_angle(yaw_rad - camera_yaw(world_from_cam)))
