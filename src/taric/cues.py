"""Exploration cue, EzReal goal pyramid and visibility gate (paper Sec. III-A.1 and III-A.2).

Boxes are float pixel rectangles ``(u0, v0, u1, v1)`` (left, top, right, bottom; u right, v
down), tiles are listed row-major (top-left first).

Decisions where the paper is silent (documented in the README too):

* **Exploration partition.** ``CueConfig.exploration_grid`` (default ``(1, 4)``): four
  full-height vertical strips. The exploration cue is a direction, and a strip contains all
  there is in that direction, the near path and the far landmark alike.
* **Pyramid placement.** The goal region is the smallest box covering the top-K exploration
  tiles (a contiguous rectangle even when the K tiles are not adjacent). The EzReal 2x3, 4x6 and
  8x12 grids are laid over that box, so the pyramid's resolution follows the region.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from taric.config import CueConfig
from taric.geometry import PinholeCamera, camera_yaw
from taric.types import check_scores

__all__ = [
    "PYRAMID_GRIDS",
    "ExplorationCue",
    "GoalCue",
    "apparent_goal_point",
    "box_centers",
    "covering_box",
    "exploration_cue",
    "fuse_mid",
    "fuse_pyramid",
    "goal_cue",
    "image_box",
    "peakedness",
    "pixel_bearing",
    "pyramid_boxes",
    "tile_boxes",
    "top_k_tiles",
]

#: EzReal's coarse, mid and fine grids as (rows, cols).
PYRAMID_GRIDS: tuple[tuple[int, int], ...] = ((2, 3), (4, 6), (8, 12))
_STD_GAIN = 1.5


def image_box(camera: PinholeCamera) -> NDArray[np.float64]:
    """The whole image as a box."""
    return np.array([0.0, 0.0, float(camera.width), float(camera.height)])


def tile_boxes(region: ArrayLike, rows: int, cols: int) -> NDArray[np.float64]:
    """Split ``region`` (u0, v0, u1, v1) into a rows x cols grid; (rows*cols, 4), row-major."""
    box = np.asarray(region, dtype=np.float64)
    if box.shape != (4,) or not np.all(np.isfinite(box)) or box[2] <= box[0] or box[3] <= box[1]:
        raise ValueError(
            f"region must be a finite (u0, v0, u1, v1) with u1 > u0, v1 > v0, actual: {region!s}"
        )
    if rows < 1 or cols < 1:
        raise ValueError(f"rows and cols must be >= 1, actual values: {rows}, {cols}")
    return _tile_boxes(tuple(box.tolist()), int(rows), int(cols)).copy()


@functools.lru_cache(maxsize=1024)
def _tile_boxes(box: tuple[float, float, float, float], rows: int, cols: int) -> NDArray[np.float64]:
    """``tile_boxes`` of a checked region, memoised (the exploration grid and the goal pyramid's
    regions recur every step); callers get a copy."""
    us = np.linspace(box[0], box[2], cols + 1)
    vs = np.linspace(box[1], box[3], rows + 1)
    u0, v0 = np.meshgrid(us[:-1], vs[:-1])
    u1, v1 = np.meshgrid(us[1:], vs[1:])
    return np.stack([u0.ravel(), v0.ravel(), u1.ravel(), v1.ravel()], axis=1)


def box_centers(boxes: ArrayLike) -> NDArray[np.float64]:
    """Centre pixels (N, 2) of boxes (N, 4)."""
    array = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return (array[:, :2] + array[:, 2:]) / 2.0


def covering_box(boxes: ArrayLike) -> NDArray[np.float64]:
    """The smallest box containing all ``boxes`` (N, 4)."""
    array = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return np.array([array[:, 0].min(), array[:, 1].min(), array[:, 2].max(), array[:, 3].max()])


def top_k_tiles(scores: ArrayLike, k: int) -> NDArray[np.int64]:
    """Indices of the k highest scores, best first; ties go to the lower index."""
    array = np.asarray(scores, dtype=np.float64).ravel()
    if not 1 <= k <= array.size:
        raise ValueError(f"k must be in [1, {array.size}], actual value: {k}")
    return np.argsort(-array, kind="stable")[:k]


def pixel_bearing(camera: PinholeCamera, world_from_cam: NDArray[np.float64], pixel_uv: ArrayLike) -> float:
    """World yaw of the ray back-projected through ``pixel_uv`` (the ray's ground-plane direction)."""
    ray_in_world = world_from_cam[:3, :3] @ camera.pixel_to_ray(np.asarray(pixel_uv, dtype=np.float64))
    if np.hypot(ray_in_world[0], ray_in_world[1]) < 1e-9:
        return camera_yaw(world_from_cam)
    return float(np.arctan2(ray_in_world[1], ray_in_world[0]))


def apparent_goal_point(
    fine_scores: ArrayLike,
    region: ArrayLike,
    camera: PinholeCamera,
    world_from_cam: NDArray[np.float64],
    ground_z_m: float,
    tile_score: float,
) -> NDArray[np.float64] | None:
    """The goal's apparent ground point (x, y) in the frame's world from its fine goal tiles.

    A goal is an object standing on the ground and taller than the camera (the scenes' goals are
    2-4 m tall or parts of larger structures; the camera is at 0.8 m), so in the 8x12 fine grid
    over ``region`` it shows as a column of tiles scoring at least ``tile_score`` that runs from
    its foot, below the horizon and above the bottom row (unlit tiles under the foot: the ground in
    front of it is seen), up past the horizon. The run may skip single unlit tiles (a model's tile
    scores are noisy). The foot is the lowest of the qualifying columns' feet; the ray through that
    tile row's *top* edge (the farthest the foot can be, given its tile: the range is an upper bound,
    so that "within r" means surely within r, not within r give or take a tile's 2-4 m at the
    rows near the horizon) and the mean column of the row's qualifying tiles is intersected with
    the level ground plane z = ``ground_z_m`` (the ground under the robot: its base pose's height).

    None when no column qualifies: nothing lit; a run that stays below the horizon (a patch of
    ground or a low thing that shares a word with the goal, not a standing object); a run down to
    the bottom row (ground lit under the robot, or a goal so close that its foot is out of view:
    an earlier frame has seen it); or a foot at or above the horizon (the goal is far). The range is
    quantised by the tile rows and assumes level ground between the robot and the goal;
    ``taric.config.StopConfig`` says how the stop uses it.
    """
    rows, cols = PYRAMID_GRIDS[-1]
    scores = np.asarray(fine_scores, dtype=np.float64).reshape(rows, cols)
    lit = scores >= tile_score
    if not lit.any():
        return None
    boxes = tile_boxes(region, rows, cols).reshape(rows, cols, 4)
    rotation, origin = world_from_cam[:3, :3], world_from_cam[:3, 3]
    drop = float(origin[2]) - float(ground_z_m)
    if not drop > 0.0:
        return None
    best_row, foot_cols = -1, []
    for col in range(cols):
        column = np.flatnonzero(lit[:, col])
        if column.size == 0:
            continue
        foot = int(column[-1])
        if foot == rows - 1:
            continue  # lit down to the bottom row: no foot seen on the ground
        top = foot  # up the run from the foot, across single unlit tiles
        while top >= 2 and (lit[top - 1, col] or lit[top - 2, col]):
            top -= 1 if lit[top - 1, col] else 2
        if top == 1 and lit[0, col]:
            top = 0
        u = 0.5 * (boxes[0, col, 0] + boxes[0, col, 2])
        if _ray_z(camera, rotation, u, float(boxes[top, col, 1])) <= 1e-12:
            continue  # the run stays below the horizon: not a standing object
        if foot > best_row:
            best_row, foot_cols = foot, [col]
        elif foot == best_row:
            foot_cols.append(col)
    if best_row < 0:
        return None
    chosen = boxes[best_row, foot_cols]
    pixel = np.array([0.5 * (chosen[:, 0] + chosen[:, 2]).mean(), chosen[0, 1]])
    ray = rotation @ camera.pixel_to_ray(pixel)
    if not ray[2] < -1e-9:
        return None  # the foot's tile reaches the horizon: no bound on its range
    t = drop / -float(ray[2])
    return np.array([origin[0] + t * ray[0], origin[1] + t * ray[1]])


def _ray_z(camera: PinholeCamera, rotation: NDArray[np.float64], u: float, v: float) -> float:
    """The world z component of the ray through pixel (u, v) (>= 0: at or above the horizon)."""
    return float((rotation @ camera.pixel_to_ray(np.array([u, v])))[2])


@dataclass(frozen=True, kw_only=True, eq=False)
class ExplorationCue:
    """Top-K exploration tiles and the region the goal pyramid is laid over (Sec. III-A.1)."""

    top_indices: NDArray[np.int64]
    """Indices of the top-K tiles, best first."""
    region: NDArray[np.float64]
    """Box covering the top-K tiles: where goal extraction runs."""
    center_px: NDArray[np.float64]
    """Centre pixel of the top tile; its ray is the exploration bearing d_e."""


def exploration_cue(scores: ArrayLike, boxes: ArrayLike, k: int) -> ExplorationCue:
    """Rank exploration tiles by relevance to x_e and keep the top K (paper Sec. III-A.1)."""
    tiles = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    values = check_scores(scores, tiles.shape[0], "exploration tile scores")
    top = top_k_tiles(values, k)
    return ExplorationCue(
        top_indices=top, region=covering_box(tiles[top]), center_px=box_centers(tiles[top[0]])[0]
    )


def pyramid_boxes(region: ArrayLike) -> tuple[NDArray[np.float64], ...]:
    """The EzReal 2x3, 4x6 and 8x12 grids laid over ``region``; each (rows*cols, 4), row-major."""
    return tuple(tile_boxes(region, rows, cols) for rows, cols in PYRAMID_GRIDS)


def _children(grid: NDArray[np.float64]) -> NDArray[np.float64]:
    """(2R, 2C) -> (R, C, 4): the 2x2 children of every parent cell."""
    rows, cols = grid.shape[0] // 2, grid.shape[1] // 2
    return grid.reshape(rows, 2, cols, 2).transpose(0, 2, 1, 3).reshape(rows, cols, 4)


def _gain(children: NDArray[np.float64]) -> NDArray[np.float64]:
    return _STD_GAIN ** np.clip(children.std(axis=-1), 0.0, 1.0)


def _as_grid(scores: ArrayLike, shape: tuple[int, int], name: str) -> NDArray[np.float64]:
    array = np.asarray(scores, dtype=np.float64)
    if (
        array.size != shape[0] * shape[1]
        or array.ndim not in (1, 2)
        or (array.ndim == 2 and array.shape != shape)
    ):
        raise ValueError(
            f"{name} must have shape {shape} or ({shape[0] * shape[1]},), actual shape: {array.shape}"
        )
    return check_scores(array.ravel(), shape[0] * shape[1], name).reshape(shape)


def _fuse_mid(mid: NDArray[np.float64], fine: NDArray[np.float64]) -> NDArray[np.float64]:
    children = _children(fine)
    top2 = np.sort(children, axis=-1)[..., -2:].sum(axis=-1)
    return mid + _gain(children) * top2


def _fuse_coarse(coarse: NDArray[np.float64], fused_mid: NDArray[np.float64]) -> NDArray[np.float64]:
    children = _children(fused_mid)
    return coarse + _gain(children) * children.max(axis=-1)


def _levels(s2x3: ArrayLike, s4x6: ArrayLike, s8x12: ArrayLike) -> tuple[NDArray[np.float64], ...]:
    names = ("s2x3", "s4x6", "s8x12")
    return tuple(
        _as_grid(s, shape, name)
        for s, shape, name in zip((s2x3, s4x6, s8x12), PYRAMID_GRIDS, names, strict=True)
    )


def fuse_mid(s4x6: ArrayLike, s8x12: ArrayLike) -> NDArray[np.float64]:
    """Fused mid level (4, 6): s_mid + 1.5**clip(std(children), 0, 1) * sum(top-2 children),
    over the 2x2 fine children of each mid cell."""
    return _fuse_mid(_as_grid(s4x6, PYRAMID_GRIDS[1], "s4x6"), _as_grid(s8x12, PYRAMID_GRIDS[2], "s8x12"))


def fuse_pyramid(s2x3: ArrayLike, s4x6: ArrayLike, s8x12: ArrayLike) -> NDArray[np.float64]:
    """EzReal bottom-up fusion to the coarse level (2, 3).

    Each mid cell adds ``1.5**std(children) * sum(top-2 children)`` of its 2x2 fine children;
    each coarse cell adds ``1.5**std(children) * max(children)`` of its fused mid children; std
    clipped to [0, 1]. Scores are raw tile scores in [0, 1]; fused scores may exceed 1.
    """
    coarse, mid, fine = _levels(s2x3, s4x6, s8x12)
    return _fuse_coarse(coarse, _fuse_mid(mid, fine))


def peakedness(scores: ArrayLike, eps: float = 1e-6) -> float:
    """Peakedness ratio r = max(s) / (mean(s) + eps) (paper Sec. III-A.2); ~1 for a flat map."""
    array = np.asarray(scores, dtype=np.float64).ravel()
    if array.size == 0 or not np.all(np.isfinite(array)) or np.any(array < 0.0):
        raise ValueError(f"scores must be a non-empty array of finite non-negative values, actual: {array}")
    return float(array.max() / (array.mean() + eps))


@dataclass(frozen=True, kw_only=True, eq=False)
class GoalCue:
    """Result of goal extraction inside the exploration region (Sec. III-A.2)."""

    visible: bool
    """visible_t: peakedness ratio above tau_vis."""
    ratio: float
    """Peakedness r_t of the fused coarse level."""
    fused_coarse: NDArray[np.float64]
    """Fused coarse saliency (2, 3)."""
    top_px: NDArray[np.float64]
    """Focus pixel of the best coarse tile (per ``CueConfig.focus``), even when not visible."""

    @property
    def focus_px(self) -> NDArray[np.float64] | None:
        """o_t: the focus pixel when visible, else None (paper: o_t = empty set)."""
        return self.top_px if self.visible else None


def goal_cue(
    s2x3: ArrayLike, s4x6: ArrayLike, s8x12: ArrayLike, region: ArrayLike, config: CueConfig
) -> GoalCue:
    """Fuse the pyramid over ``region``, gate visibility and pick the focus pixel o_t."""
    coarse, mid, fine = _levels(s2x3, s4x6, s8x12)
    fused_mid = _fuse_mid(mid, fine)
    fused = _fuse_coarse(coarse, fused_mid)
    ratio = peakedness(fused, config.eps)
    best = int(np.argmax(fused))
    if config.focus == "coarse":
        focus = _tile_center(region, PYRAMID_GRIDS[0], best)
    else:
        focus = _tile_center(region, PYRAMID_GRIDS[2], _descend(best, fused_mid, fine))
    return GoalCue(visible=ratio > config.tau_vis, ratio=ratio, fused_coarse=fused, top_px=focus)


def _tile_center(region: ArrayLike, grid: tuple[int, int], index: int) -> NDArray[np.float64]:
    """Centre pixel of tile ``index`` (row-major) of ``grid`` laid over ``region``."""
    u0, v0, u1, v1 = np.asarray(region, dtype=np.float64)
    row, col = divmod(index, grid[1])
    return np.array([u0 + (col + 0.5) * (u1 - u0) / grid[1], v0 + (row + 0.5) * (v1 - v0) / grid[0]])


def _descend(coarse_index: int, fused_mid: NDArray[np.float64], fine: NDArray[np.float64]) -> int:
    """Row-major fine index of the best fine child of the best fused-mid child of a coarse cell."""
    row, col = divmod(coarse_index, PYRAMID_GRIDS[0][1])
    mid_block = fused_mid[2 * row : 2 * row + 2, 2 * col : 2 * col + 2]
    mid_row, mid_col = divmod(int(np.argmax(mid_block)), 2)
    mr, mc = 2 * row + mid_row, 2 * col + mid_col
    fine_block = fine[2 * mr : 2 * mr + 2, 2 * mc : 2 * mc + 2]
    fine_row, fine_col = divmod(int(np.argmax(fine_block)), 2)
    return int((2 * mr + fine_row) * PYRAMID_GRIDS[2][1] + 2 * mc + fine_col)
