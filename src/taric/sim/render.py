"""CPU-fast renderer of a 2.5D ``World``: the column ("voxel space") method for a level camera.

The simulator's camera is **level**: its optical axis is horizontal and it has no roll (the robot's
camera is mounted that way; a small pitch could be added later by shifting the horizon row per
column). For a level camera every image column ``u`` is a vertical fan of rays that share one
ground-plane direction, at azimuth ``alpha = atan((cx - u_c) / fx)`` from the camera's yaw (positive
left, REP-103; ``u_c = u + 0.5`` is the pixel centre). Each column is rendered independently:

1. march the grid cells crossed by the ground-plane ray with an exact 2-D DDA (Amanatides & Woo,
   "A fast voxel traversal algorithm for ray tracing", Eurographics 1987), from the camera out to
   ``max_range_m`` of horizontal distance, keeping a y-buffer: the topmost image row filled so far,
   starting below the image bottom;
2. a cell crossed between horizontal distances ``r_in`` and ``r_out`` is a solid column up to its
   ``top_m``; pixel row ``v`` sees it iff its ray passes below the top at ``r_in`` or ``r_out``, i.e.
   ``v + 0.5 >= min(row(top, r_in), row(top, r_out))`` with
   ``row(h, r) = cy - fy * (h - cam_z) / (r * cos(alpha))`` (the forward depth is ``r * cos(alpha)``).
   The rows between that and the y-buffer are filled, front to back, so nearer cells occlude farther
   ones;
3. each filled pixel gets its exact depth: where its ray is above the top at ``r_in`` it meets the
   top plane inside the cell, z-depth ``(cam_z - top) / yn`` with ``yn = (v + 0.5 - cy) / fy``; else
   it hits the cell's vertical front face at ``r_in``, z-depth ``r_in * cos(alpha)``;
4. a column stops when the y-buffer reaches row 0, when no cell of the world's tallest top could
   still fill a row (an exact bound), or at the range; the rows left are sky.

Accuracy: the geometry is exact for the raster (every cell is a flat-topped prism) at pixel centres,
up to float rounding (depth is float32, ~1e-7 relative); there is no anti-aliasing, so a pixel shows
what its centre ray hits. The surface is the blocky raster itself: features are resolved to
``cell_m`` in x and y. A camera counts as level within ``LEVEL_TOL`` (1e-6) of pitch and roll.

Conventions:

* ``max_range_m`` is a horizontal distance from the camera; nothing farther is drawn (sky there), so
  every finite depth is ``<= max_range_m``.
* Outside the grid there is nothing to hit: rays leaving the grid see sky at the horizon.
* Below every cell the ground is solid (the column is filled from -inf to ``top_m``), so only
  ``top_m`` matters for geometry; ``ground_m`` is not read. Labels are the hit cell's terrain and
  object, on its vertical faces too. A camera outside the grid therefore sees the grid as a solid
  block, its edge cells' side faces included.
* The world is treated as static: the renderer reads the world's arrays in place where their dtype
  and layout allow (else it copies them), and takes the tallest top and the object colours once;
  build a new ``Renderer`` after editing a world.

Run frames: ``render_runs(pose)`` makes the same march record one *run* per fill (column, rows
[v0, v1), the cell's labels, its face depth and its top's drop below the camera) instead of writing
pixels; a fill that continues the column's last run (the same labels and top, every new row on the
top plane: flat ground over many cells) extends it, with the same depths bit for bit (``_emit``).
``RunFrame`` builds the pixel arrays on first access, equal to ``render(pose, rgb=False)``'s; the
run buffers are the renderer's, reused once no frame or array refers to them.

Empty blocks: the world's tops are also kept per block of 16 x 16 cells (8 m at 0.5 m), as the
block's tallest. On entering a block, the column asks whether any cell of it could pass the
per-cell pre-test (the tallest top against the y-buffer's threshold at the farther end of the ray's
stretch in the block, an exact superset); if not, it jumps to the first cell after the block in one
step: the DDA's boundary times are ``t_first + k * t_delta`` (a product, not a running sum), so the
jump lands in the cell, at the distance and on the face that stepping cell by cell would. Nothing in
the image changes (``tests/test_render.py`` renders the scenes' views with the skipping disabled and
compares bit for bit); down open views it skips most of the far field.

Performance: ``render(pose, rgb=False)`` leaves out the colour image (depth and labels only, what
``SimPerception`` reads) and so takes less time; ``Renderer(threads=...)`` sets the numba threads of
the column loop (see ``Renderer``). ``benchmarks/bench_render.py --scenes`` times the real scenes.
Measured results and the history of these decisions: docs/decisions.md, section src/taric/sim/render.py.

Colour, for a readable image (roads grey, grass green, water blue, buildings beige, objects in their
colour): the object's colour where ``object_id >= 0``, else the terrain class colour (``COLOURS``);
vertical faces are darker than tops, by face orientation (normal along x: x0.78, along y: x0.62) so
that buildings read as 3-D; a deterministic per-cell texture (a hash of (row, col), +-8 % brightness);
haze towards the horizon sky colour with factor ``1 - exp(-d / 1500 m)``, ``d`` the horizontal distance
(tabulated every 0.25 m); the sky is a vertical gradient from the horizon colour to a deeper blue.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from taric.geometry import BASE_FROM_OPTICAL, PinholeCamera, camera_yaw, check_pose, pose_from_xy_yaw
from taric.sim.world import COLOURS, World

__all__ = [
    "DEFAULT_CAMERA",
    "FACE_SHADE_X",
    "FACE_SHADE_Y",
    "HAZE_DISTANCE_M",
    "LEVEL_TOL",
    "SKY",
    "SKY_HORIZON_RGB",
    "SKY_ZENITH_RGB",
    "TEXTURE_AMPLITUDE",
    "Frame",
    "Renderer",
    "RunFrame",
    "level_camera_pose",
    "run_depth_m",
]

DEFAULT_CAMERA = PinholeCamera.from_hfov(640, 480, math.radians(90.0))
"""The simulator's camera: 640 x 480 pixels, 90 deg horizontal field of view."""
SKY = 255
"""Terrain label of sky pixels."""
LEVEL_TOL = 1e-6
"""Largest |sin| of the camera's pitch or roll accepted as level."""
SKY_HORIZON_RGB = (200, 214, 228)
"""Sky colour at the horizon; also the haze colour."""
SKY_ZENITH_RGB = (95, 145, 215)
"""Sky colour 60 deg and more above the horizon."""
HAZE_DISTANCE_M = 1500.0
"""Haze: blend factor towards the horizon colour is 1 - exp(-d / HAZE_DISTANCE_M)."""
FACE_SHADE_X = 0.78
"""Brightness factor of vertical faces whose normal is along world x (east/west faces)."""
FACE_SHADE_Y = 0.62
"""Brightness factor of vertical faces whose normal is along world y (north/south faces)."""
TEXTURE_AMPLITUDE = 0.08
"""Per-cell brightness texture, +- this fraction."""
HAZE_SAMPLES_PER_M = 4.0
"""The haze factor is tabulated every 0.25 m (colour error < 0.03 of a level: invisible)."""

BLOCK_SHIFT = 4
"""Blocks of 2**BLOCK_SHIFT cells a side carry their tallest top: a column jumps over a block none of
whose cells can fill a row (an exact bound: the image is the same). 16 cells was the fastest of
8, 16 and 32 on benchmark views (``docs/decisions.md``)."""

_POOL_SIZE = 8
"""Run buffers a renderer keeps for reuse (a frame in use holds one; ~10 MB each at 640 x 480)."""

_SKY_GRADIENT_RAD = math.radians(60.0)
_TOP, _FACE_X, _FACE_Y = 0, 1, 2
_BIG = 1e30


@dataclass(frozen=True, eq=False)
class Frame:
    """One rendered image and its per-pixel ground truth (fresh arrays, owned by the caller)."""

    rgb: NDArray[np.uint8] | None
    """(H, W, 3) colour image; None when rendered with ``rgb=False``."""
    depth_m: NDArray[np.float32]
    """(H, W) z-depth along the optical axis, metres; +inf for sky and beyond range."""
    terrain: NDArray[np.uint8]
    """(H, W) terrain class of the surface seen; ``SKY`` (255) for sky."""
    object_id: NDArray[np.int32]
    """(H, W) index into ``world.objects`` of the object seen, -1 for none."""


@dataclass(frozen=True, eq=False)
class RunFrame:
    """A labels-only frame as *runs*: one record per cell a column's march fills, the rows
    ``[v0, v1)`` of column ``u``, front to back within each column (``Renderer.render_runs``).

    A run is one cell seen over contiguous rows, so its labels are constant and its depth follows
    from two numbers: row v of a run shows the cell's top plane at z-depth ``max(drop / yn[v],
    depth_face)`` where ``yn[v] > 0`` and ``drop > yn[v] * depth_face`` (its ray is above the top at
    the cell's entry), else the vertical front face at ``depth_face``; ``drop`` is the camera's
    height above the top, ``depth_face`` the entry distance times cos(alpha), and ``yn[v] = (v + 0.5
    - cy) / fy`` (``run_depth_m``, the pixel kernel's arithmetic), so the depth rounded to float32
    is the pixel frame's bit for bit. Rows ``[0, sky_rows[u])`` of column u are sky. A few thousand
    runs (flat streets) to ~20,000 (hilly Wild) stand for the 307,200 pixels of a 640 x 480 frame:
    what ``SimPerception`` reads, summed over runs.

    ``depth_m``, ``terrain`` and ``object_id`` are the pixel arrays of ``Frame``, equal to
    ``Renderer.render(pose, rgb=False)``'s, built on first access (for any reader of pixels); ``rgb``
    is None. The run arrays are views of the renderer's buffers, which it reuses only once no frame
    and no array taken from one refers to them; they must not be changed in place.
    """

    width: int
    height: int
    first: NDArray[np.int64]
    """(W,) the runs of column u are at ``first[u]:end[u]`` of the run arrays (which may hold
    unused entries between columns)."""
    end: NDArray[np.int64]
    """(W,) see ``first``."""
    v0: NDArray[np.int32]
    """(n,) first row of each run."""
    v1: NDArray[np.int32]
    """(n,) row after the last of each run (v1 > v0)."""
    run_terrain: NDArray[np.uint8]
    """(n,) terrain class of the cell of each run."""
    run_object: NDArray[np.int32]
    """(n,) object id of the cell of each run, -1 for none."""
    depth_face: NDArray[np.float64]
    """(n,) z-depth of the cell's front face."""
    drop: NDArray[np.float64]
    """(n,) camera height above the cell's top, metres (negative: the top is above the camera)."""
    sky_rows: NDArray[np.int32]
    """(W,) rows above this one, in each column, are sky."""
    yn: NDArray[np.float64]
    """(H,) (v + 0.5 - cy) / fy of each row (shared with the renderer: read only)."""
    inv_yn: NDArray[np.float64]
    """(H,) 1 / yn where yn > 0, else 0 (shared with the renderer: read only)."""
    rgb: None = None
    """No colour image (as a ``Frame`` rendered with ``rgb=False``)."""

    @property
    def n_runs(self) -> int:
        return int(np.sum(self.end - self.first))

    @cached_property
    def _pixels(self) -> tuple[NDArray[np.float32], NDArray[np.uint8], NDArray[np.int32]]:
        depth = np.empty((self.height, self.width), dtype=np.float32)
        terrain = np.empty((self.height, self.width), dtype=np.uint8)
        object_id = np.empty((self.height, self.width), dtype=np.int32)
        _paint_runs(self, depth, terrain, object_id)
        return depth, terrain, object_id

    @property
    def depth_m(self) -> NDArray[np.float32]:
        """(H, W) z-depth, as ``Frame.depth_m`` (built once, on first access)."""
        return self._pixels[0]

    @property
    def terrain(self) -> NDArray[np.uint8]:
        """(H, W) terrain class, as ``Frame.terrain`` (built once, on first access)."""
        return self._pixels[1]

    @property
    def object_id(self) -> NDArray[np.int32]:
        """(H, W) object id, as ``Frame.object_id`` (built once, on first access)."""
        return self._pixels[2]


def level_camera_pose(x_m: float, y_m: float, yaw_rad: float, z_m: float) -> NDArray[np.float64]:
    """``world_from_cam`` of a level camera at (x, y, z) looking along ``yaw_rad`` (REP-103)."""
    pose = pose_from_xy_yaw(x_m, y_m, yaw_rad, z_m)
    pose[:3, :3] = pose[:3, :3] @ BASE_FROM_OPTICAL
    return pose


class Renderer:
    """Renders RGB, z-depth, terrain and object labels of a ``World`` seen by a level pinhole camera.

    See the module docstring for the method, its accuracy and its conventions. The first ``render``
    compiles the numba kernel (cached on disk, so later processes only load it).

    ``threads``: numba threads for the column loop (None: numba's current setting, all cores by
    default). Use 1 when other processes keep the cores busy, e.g. one simulator worker per core:
    an oversubscribed OpenMP pool stalls at every join (measured on 2 cores with one held by another
    process: 63 fps with 2 threads, 243 fps with 1, at 640 x 480). The output does not depend on it.
    """

    def __init__(
        self, world: World, camera: PinholeCamera, max_range_m: float = 500.0, *, threads: int | None = None
    ) -> None:
        if not isinstance(world, World):
            raise TypeError(f"world must be a World, actual type: {type(world).__name__}")
        if not isinstance(camera, PinholeCamera):
            raise TypeError(f"camera must be a PinholeCamera, actual type: {type(camera).__name__}")
        if not (math.isfinite(max_range_m) and max_range_m > 0):
            raise ValueError(f"max_range_m must be finite and > 0, actual value: {max_range_m!r}")
        self.world = world
        self.camera = camera
        self.max_range_m = float(max_range_m)
        # numba.config sets NUMBA_NUM_THREADS through globals(), out of sight of a type checker
        most = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
        if threads is not None and not (isinstance(threads, int) and 1 <= threads <= most):
            raise ValueError(f"threads must be None or an int in [1, {most}], actual value: {threads!r}")
        self.threads = threads
        terrain = np.ascontiguousarray(world.terrain, dtype=np.uint8).ravel()
        top_m = np.ascontiguousarray(world.top_m, dtype=np.float32).ravel()
        object_id = np.ascontiguousarray(world.object_id, dtype=np.int32).ravel()
        _check_labels(world, terrain, top_m, object_id)
        rows, cols = (int(n) for n in world.shape)
        origin_x, origin_y = (float(value) for value in world.origin_m)
        max_top_m = float(top_m.max())
        cell_m = float(world.cell_m)
        block_top_m = _block_maxima(top_m.reshape(rows, cols), BLOCK_SHIFT)
        self._grid = _Grid(
            terrain,
            top_m,
            object_id,
            rows,
            cols,
            origin_x,
            origin_y,
            cell_m,
            max_top_m,
            block_top_m.ravel(),
            BLOCK_SHIFT,
            block_top_m.shape[1],
        )
        yn = (np.arange(camera.height) + 0.5 - camera.cy) / camera.fy
        self._tables = _Tables(
            yn=yn,
            inv_yn=np.divide(1.0, yn, out=np.zeros_like(yn), where=yn > 0.0),
            terrain_rgb=COLOURS.astype(np.float32),
            # A spare row so that the table is never empty.
            object_rgb=np.array([o.colour for o in world.objects] + [(0, 0, 0)], dtype=np.float32),
            sky_rgb=_sky_gradient(yn),
            haze=_haze_table(self.max_range_m),
        )
        self._pool: list[_Runs] = []
        self._free_references = -1
        self._run_first = np.arange(camera.width, dtype=np.int64) * camera.height
        self._run_first.flags.writeable = False

    def render_runs(self, world_from_cam: NDArray[np.float64]) -> RunFrame:
        """The labels-only view of ``world_from_cam`` as runs (``RunFrame``): the same march as
        ``render``, without writing a pixel; its pixel arrays equal ``render(pose, rgb=False)``'s.

        The runs go into buffers of this renderer that no live frame uses (so the memory is reused,
        not mapped afresh per frame); not thread-safe (one renderer per thread). Raises as
        ``render``.
        """
        pose = check_pose(world_from_cam, "world_from_cam")
        _check_level(pose)
        cam = self.camera
        runs = self._free_buffers()
        out = _Out(
            np.empty((0, 0, 3), dtype=np.uint8),
            np.empty((0, 0), np.float32),
            np.empty((0, 0), np.uint8),
            np.empty((0, 0), np.int32),
            cam.height,
            *runs,
        )
        if self.threads == 1 or (self.threads is None and numba.get_num_threads() == 1):
            first = np.empty(cam.width, dtype=np.int64)
            _render_runs_serial(self._grid, self._view(pose), self._tables, out, first)
        else:
            self._run_kernel(pose, out)
            first = self._run_first
        return RunFrame(  # views of the buffers: their references mark the buffers in use
            width=cam.width,
            height=cam.height,
            first=first,
            end=first + runs.per_column,
            v0=runs.v0[:],
            v1=runs.v1[:],
            run_terrain=runs.terrain[:],
            run_object=runs.object_id[:],
            depth_face=runs.depth_face[:],
            drop=runs.drop[:],
            sky_rows=runs.sky_rows.copy(),
            yn=self._tables.yn,
            inv_yn=self._tables.inv_yn,
        )

    def _free_buffers(self) -> _Runs:
        """Run buffers that no frame uses any more (their arrays are referenced only by the pool:
        a frame holds views of them, and a view of a view keeps the owner as its base), else new
        ones (pooled while the pool has fewer than ``_POOL_SIZE``). Reused memory is already mapped
        and cached; fresh memory costs a page fault per 4 KiB, more than the march of a frame."""
        for runs in self._pool:
            if _references(runs) == self._free_references:
                return runs
        cam = self.camera
        size = cam.width * cam.height  # at most one run per row of every column
        runs = _Runs(
            per_column=np.zeros(cam.width, dtype=np.int64),
            v0=np.empty(size, dtype=np.int32),
            v1=np.empty(size, dtype=np.int32),
            terrain=np.empty(size, dtype=np.uint8),
            object_id=np.empty(size, dtype=np.int32),
            depth_face=np.empty(size, dtype=np.float64),
            drop=np.empty(size, dtype=np.float64),
            sky_rows=np.empty(cam.width, dtype=np.int32),
        )
        if len(self._pool) < _POOL_SIZE:
            self._pool.append(runs)
            if self._free_references < 0:
                self._free_references = _references(runs)  # with no frame: the pool's own
        return runs

    def _view(self, pose: NDArray[np.float64]) -> _View:
        cam = self.camera
        x, y, z = (float(value) for value in pose[:3, 3])
        intrinsics = (float(cam.fx), float(cam.cx), float(cam.fy), float(cam.cy))
        return _View(x, y, z, camera_yaw(pose), *intrinsics, self.max_range_m)

    def _run_kernel(self, pose: NDArray[np.float64], out: _Out) -> None:
        view = self._view(pose)
        if self.threads is None:
            _render_kernel(self._grid, view, self._tables, out)
            return
        previous = numba.get_num_threads()
        numba.set_num_threads(self.threads)  # thread-local in numba: restored below
        try:
            _render_kernel(self._grid, view, self._tables, out)
        finally:
            numba.set_num_threads(previous)

    def render(self, world_from_cam: NDArray[np.float64], *, rgb: bool = True) -> Frame:
        """Render the view of a level camera at ``world_from_cam`` (4x4, optical frame).

        ``rgb=False`` renders depth and labels only (``Frame.rgb`` is None), identical to those of a
        colour render and 1.2-1.5x faster at 640 x 480: for consumers of the labels, e.g.
        ``SimPerception``.

        Raises ValueError for an invalid pose (see ``check_pose``) or a camera that is not level.
        """
        if not isinstance(rgb, bool):
            raise TypeError(f"rgb must be a bool, actual type: {type(rgb).__name__}")
        pose = check_pose(world_from_cam, "world_from_cam")
        _check_level(pose)
        cam = self.camera
        shape = (cam.height, cam.width)
        colour = np.empty((*shape, 3) if rgb else (0, 0, 3), dtype=np.uint8)  # (0, 0, 3): no colour
        frame = Frame(
            rgb=colour if rgb else None,
            depth_m=np.empty(shape, dtype=np.float32),
            terrain=np.empty(shape, dtype=np.uint8),
            object_id=np.empty(shape, dtype=np.int32),
        )
        out = _Out(colour, frame.depth_m, frame.terrain, frame.object_id, cam.height, *_NO_RUNS)
        self._run_kernel(pose, out)
        return frame


def _check_level(world_from_cam: NDArray[np.float64]) -> None:
    """ValueError unless the optical axis is horizontal and the image x axis too (y points down)."""
    rotation = world_from_cam[:3, :3]
    sin_pitch = float(rotation[2, 2])  # up-component of the optical axis (+ = looking up)
    # Roll about the forward axis, right-handed (REP-103): positive lowers the image's right side.
    roll_rad = math.atan2(-float(rotation[2, 0]), -float(rotation[2, 1]))
    problems = []
    if abs(sin_pitch) > LEVEL_TOL:
        pitch_deg = math.degrees(math.asin(min(1.0, max(-1.0, sin_pitch))))
        problems.append(f"pitched by {pitch_deg:.6g} deg (+ = up)")
    if abs(math.sin(roll_rad)) > LEVEL_TOL or math.cos(roll_rad) < 0.0:
        problems.append(f"rolled by {math.degrees(roll_rad):.6g} deg")
    if problems:
        raise ValueError(
            "the renderer needs a level camera (optical axis horizontal, no roll: the simulator's "
            f"camera is level); world_from_cam is {' and '.join(problems)}"
        )


def _check_labels(
    world: World, terrain: NDArray[np.uint8], top_m: NDArray[np.float32], object_id: NDArray[np.int32]
) -> None:
    """ValueError unless every class has a colour, every object id an object and every top is finite."""
    if terrain.size == 0:
        raise ValueError(f"world must have at least one cell, actual shape: {world.shape}")
    if int(terrain.max()) >= len(COLOURS):
        raise ValueError(f"world.terrain classes must be < {len(COLOURS)}, actual max: {int(terrain.max())}")
    low, high = int(object_id.min()), int(object_id.max())
    if low < -1 or high >= len(world.objects):
        raise ValueError(
            f"world.object_id must be in [-1, {len(world.objects)}) (len(world.objects)), "
            f"actual range: [{low}, {high}]"
        )
    if not np.all(np.isfinite(top_m)):
        raise ValueError("world.top_m must be finite")


def _references(runs: _Runs) -> int:
    """The references to the run arrays of a buffer set (a frame's views add one each)."""
    return (
        sys.getrefcount(runs.v0)
        + sys.getrefcount(runs.v1)
        + sys.getrefcount(runs.terrain)
        + sys.getrefcount(runs.object_id)
        + sys.getrefcount(runs.depth_face)
        + sys.getrefcount(runs.drop)
    )


def _block_maxima(top_m: NDArray[np.float32], shift: int) -> NDArray[np.float32]:
    """The tallest top of each block of 2**shift x 2**shift cells (the last blocks may be partial)."""
    size = 1 << shift
    rows, cols = top_m.shape
    padded = np.full((-(-rows // size) * size, -(-cols // size) * size), -np.inf, dtype=np.float32)
    padded[:rows, :cols] = top_m
    n_rows, n_cols = padded.shape[0] // size, padded.shape[1] // size
    return padded.reshape(n_rows, size, n_cols, size).max(axis=(1, 3))


def _sky_gradient(yn: NDArray[np.float64]) -> NDArray[np.uint8]:
    """(H, 3) sky colour per image row: horizon colour at and below the horizon, bluer above."""
    elevation = np.arctan(-yn)
    t = np.clip(elevation / _SKY_GRADIENT_RAD, 0.0, 1.0)[:, None]
    horizon = np.asarray(SKY_HORIZON_RGB, dtype=np.float64)
    zenith = np.asarray(SKY_ZENITH_RGB, dtype=np.float64)
    return np.round((1.0 - t) * horizon + t * zenith).astype(np.uint8)


def _haze_table(max_range_m: float) -> NDArray[np.float64]:
    """Haze factor 1 - exp(-d / HAZE_DISTANCE_M) at the centres of bins of 1 / HAZE_SAMPLES_PER_M m."""
    distance_m = (np.arange(int(max_range_m * HAZE_SAMPLES_PER_M) + 2) + 0.5) / HAZE_SAMPLES_PER_M
    return 1.0 - np.exp(-distance_m / HAZE_DISTANCE_M)


# -- numba kernel -----------------------------------------------------------------------------------
# The kernel takes flat arrays and scalars bundled in named tuples (numba passes them as structs).


class _Grid(NamedTuple):
    """The world raster, flattened row-major (cell = row * n_cols + col)."""

    terrain: NDArray[np.uint8]
    top_m: NDArray[np.float32]
    object_id: NDArray[np.int32]
    n_rows: int
    n_cols: int
    origin_x: float
    origin_y: float
    cell_m: float
    max_top_m: float
    """The tallest top in the world (for the early stop of a column)."""
    block_top_m: NDArray[np.float32]
    """The tallest top of each block of ``2**block_shift`` x ``2**block_shift`` cells, row-major."""
    block_shift: int
    n_block_cols: int


class _View(NamedTuple):
    """The level camera: position, yaw of the optical axis, intrinsics, range."""

    x: float
    y: float
    z: float
    yaw: float
    fx: float
    cx: float
    fy: float
    cy: float
    max_range_m: float


class _Tables(NamedTuple):
    """Per-row and colour lookup tables of a Renderer."""

    yn: NDArray[np.float64]
    """(H,) (v + 0.5 - cy) / fy, the downward slope of row v's ray per metre of depth."""
    inv_yn: NDArray[np.float64]
    """(H,) 1 / yn where yn > 0, else 0."""
    terrain_rgb: NDArray[np.float32]
    object_rgb: NDArray[np.float32]
    sky_rgb: NDArray[np.uint8]
    """(H, 3) sky colour per row."""
    haze: NDArray[np.float64]


class _Runs(NamedTuple):
    """Run buffers of a renderer: column u's runs at ``[first[u], first[u] + per_column[u])``, with
    ``first[u] = u * H`` when columns are marched in parallel, packed one after the other with one
    thread (``Renderer.render_runs``)."""

    per_column: NDArray[np.int64]
    """(W,) runs per column."""
    v0: NDArray[np.int32]
    v1: NDArray[np.int32]
    terrain: NDArray[np.uint8]
    object_id: NDArray[np.int32]
    depth_face: NDArray[np.float64]
    drop: NDArray[np.float64]
    sky_rows: NDArray[np.int32]


_NO_RUNS = _Runs(
    np.zeros(0, np.int64),
    np.zeros(0, np.int32),
    np.zeros(0, np.int32),
    np.zeros(0, np.uint8),
    np.zeros(0, np.int32),
    np.zeros(0),
    np.zeros(0),
    np.zeros(0, np.int32),
)


class _Out(NamedTuple):
    """Where a render goes: the pixel arrays, or (when ``run_count`` is not empty) the runs."""

    rgb: NDArray[np.uint8]
    depth_m: NDArray[np.float32]
    terrain: NDArray[np.uint8]
    object_id: NDArray[np.int32]
    height: int
    run_count: NDArray[np.int64]
    """(W,) runs per column; empty when rendering pixels (the run fields below are then unused)."""
    run_v0: NDArray[np.int32]
    run_v1: NDArray[np.int32]
    run_terrain: NDArray[np.uint8]
    run_object: NDArray[np.int32]
    run_depth_face: NDArray[np.float64]
    run_drop: NDArray[np.float64]
    sky_rows: NDArray[np.int32]


@numba.njit(cache=True, parallel=True)
def _render_kernel(grid, view, tables, out):
    """Render every image column (in parallel), then the sky left above each column, row by row.

    The prange bodies touch the named tuples only through non-inlined calls: numba drops writes to an
    array reached through a named tuple directly inside a prange (numba issues #5872, #7135)."""
    height = out.height
    width = out.run_count.size if out.run_count.size > 0 else out.depth_m.shape[1]
    ybuf = np.empty(width, dtype=np.int64)
    for u in numba.prange(width):
        ybuf[u] = _march_column(u, u * height, grid, view, tables, out)
    if out.run_count.size > 0:
        for u in range(width):
            out.sky_rows[u] = ybuf[u]
        return
    for v in numba.prange(height):  # row-major writes: ~2x faster than column by column
        _sky_row(v, ybuf, tables, out)


@numba.njit(cache=True)
def _render_runs_serial(grid, view, tables, out, first):
    """The runs of every column, one column after the other, packed: column u's runs start at
    ``first[u]``, right after column u - 1's (with one thread, so that a frame's runs take a few
    pages of memory, not one per column of each buffer: ~4x fewer page and cache misses)."""
    base = 0
    for u in range(first.size):
        first[u] = base
        out.sky_rows[u] = _march_column(u, base, grid, view, tables, out)
        base += out.run_count[u]


@numba.njit(cache=True)
def _sky_row(v, ybuf, tables, out):
    """Write the sky into row v wherever the column's y-buffer stayed below it."""
    sky_r, sky_g, sky_b = tables.sky_rgb[v, 0], tables.sky_rgb[v, 1], tables.sky_rgb[v, 2]
    colour = out.rgb.shape[0] > 0
    for u in range(ybuf.size):
        if v < ybuf[u]:
            out.depth_m[v, u] = np.inf
            out.terrain[v, u] = SKY
            out.object_id[v, u] = -1
            if colour:
                out.rgb[v, u, 0] = sky_r
                out.rgb[v, u, 1] = sky_g
                out.rgb[v, u, 2] = sky_b


@numba.njit(cache=True)
def _march_column(u, base, grid, view, tables, out):
    """Fill one column front to back with an exact 2-D DDA; returns the y-buffer (rows < it are sky)."""
    height = out.height
    runs = out.run_count.size > 0
    n_runs = 0
    # The arrays the loop reads and writes, taken out of their named tuples once: an access through
    # the tuple inside the loop costs far more than the access itself (measured: ~190 ns a run).
    terrain, object_id, top_m, block_top_m = grid.terrain, grid.object_id, grid.top_m, grid.block_top_m
    yn, inv_yn = tables.yn, tables.inv_yn
    run_v0, run_v1, run_terrain, run_object = out.run_v0, out.run_v1, out.run_terrain, out.run_object
    run_depth_face, run_drop = out.run_depth_face, out.run_drop
    alpha = math.atan((view.cx - (u + 0.5)) / view.fx)
    cos_a = math.cos(alpha)
    dx = math.cos(view.yaw + alpha)
    dy = math.sin(view.yaw + alpha)
    # Clip the ray to the grid rectangle; a camera outside enters through an x or a y face.
    t_start, t_end, _ = _clip(grid.origin_x, grid.n_cols * grid.cell_m, view.x, dx, 0.0, view.max_range_m)
    t_start, t_end, y_entry = _clip(grid.origin_y, grid.n_rows * grid.cell_m, view.y, dy, t_start, t_end)
    if t_start >= t_end:
        if runs:
            out.run_count[u] = 0
        return height
    face = _TOP if t_start <= 0.0 else (_FACE_Y if y_entry else _FACE_X)
    col = min(max(math.floor((view.x + dx * t_start - grid.origin_x) / grid.cell_m), 0), grid.n_cols - 1)
    row = min(max(math.floor((view.y + dy * t_start - grid.origin_y) / grid.cell_m), 0), grid.n_rows - 1)
    step_c, t_delta_x, t_first_x = _dda_axis(view.x - grid.origin_x, dx, col, grid.cell_m)
    step_r, t_delta_y, t_first_y = _dda_axis(view.y - grid.origin_y, dy, row, grid.cell_m)
    # The k-th x boundary is crossed at t_first_x + k * t_delta_x (a product, not a running sum, so
    # that a block can be crossed in one jump and leave the DDA as stepping through it would).
    n_x = n_y = 0
    t_next_x, t_next_y = t_first_x, t_first_y
    ybuf = height
    slope_ca, t_stop = _thresholds(ybuf, view, grid.max_top_m, cos_a, t_end, yn)
    r_in = t_start
    shift = grid.block_shift
    mask = (1 << shift) - 1
    block = -1  # the block of the cell tested last (its bound is taken once, on entry)
    while True:
        here = (row >> shift) * grid.n_block_cols + (col >> shift)
        if here != block:
            # Steps left inside the block on each axis before the step that leaves it.
            left_x = mask - (col & mask) if step_c > 0 else (col & mask if step_c < 0 else 0)
            left_y = mask - (row & mask) if step_r > 0 else (row & mask if step_r < 0 else 0)
            exit_x = t_first_x + (n_x + left_x) * t_delta_x
            exit_y = t_first_y + (n_y + left_y) * t_delta_y
            if not _block_may_fill(view, block_top_m[here], r_in, min(min(exit_x, exit_y), t_end), slope_ca):
                # No cell of the block can fill a row: jump to the cell after it. The DDA takes an x
                # step iff t_next_x < t_next_y, so it leaves through x iff exit_x < exit_y, after
                # the y steps crossed no later than exit_x (through y: the x steps before exit_y).
                if exit_x < exit_y:
                    r_out = max(min(exit_x, t_end), r_in)
                    m = _steps_until(t_first_y, t_delta_y, n_y, left_y, exit_x, True)
                    n_x += left_x + 1
                    col += (left_x + 1) * step_c
                    n_y += m
                    row += m * step_r
                    face = _FACE_X
                else:
                    r_out = max(min(exit_y, t_end), r_in)
                    m = _steps_until(t_first_x, t_delta_x, n_x, left_x, exit_y, False)
                    n_y += left_y + 1
                    row += (left_y + 1) * step_r
                    n_x += m
                    col += m * step_c
                    face = _FACE_Y
                if r_out >= t_stop or col < 0 or col >= grid.n_cols or row < 0 or row >= grid.n_rows:
                    break
                r_in = r_out
                t_next_x = t_first_x + n_x * t_delta_x
                t_next_y = t_first_y + n_y * t_delta_y
                continue
            block = here
        next_face = _FACE_X if t_next_x < t_next_y else _FACE_Y
        r_out = max(min(min(t_next_x, t_next_y), t_end), r_in)  # max: a ray starting on a cell edge
        cell = row * grid.n_cols + col
        drop = view.z - top_m[cell]
        # Division-free pre-test, a superset of the exact test in _first_row: can this column reach
        # above the y-buffer, at its nearer distance (top above the camera) or farther (below)?
        if drop <= slope_ca * (r_out if drop > 0.0 else r_in) + 1e-9:
            new_ybuf = _first_row(drop, r_in, r_out, view, cos_a, height)
            if new_ybuf < ybuf:
                if runs:
                    n_runs = _emit(
                        base,
                        n_runs,
                        new_ybuf,
                        ybuf,
                        drop,
                        r_in * cos_a,
                        terrain[cell],
                        object_id[cell],
                        yn,
                        inv_yn,
                        run_v0,
                        run_v1,
                        run_terrain,
                        run_object,
                        run_depth_face,
                        run_drop,
                    )
                else:
                    _fill(u, new_ybuf, ybuf, cell, row, col, face, r_in, cos_a, grid, view, tables, out)
                ybuf = new_ybuf
                if ybuf <= 0:
                    break
                slope_ca, t_stop = _thresholds(ybuf, view, grid.max_top_m, cos_a, t_end, yn)
        if r_out >= t_stop:
            break
        r_in = r_out
        face = next_face
        if next_face == _FACE_X:
            col += step_c
            n_x += 1
            t_next_x = t_first_x + n_x * t_delta_x
            if col < 0 or col >= grid.n_cols:
                break
        else:
            row += step_r
            n_y += 1
            t_next_y = t_first_y + n_y * t_delta_y
            if row < 0 or row >= grid.n_rows:
                break
    if runs:
        out.run_count[u] = n_runs
    return ybuf


@numba.njit(cache=True, inline="always")
def _emit(
    base,
    n_runs,
    v_begin,
    v_end,
    drop,
    face,
    label,
    obj,
    yn,
    inv_yn,
    run_v0,
    run_v1,
    run_terrain,
    run_object,
    run_depth_face,
    run_drop,
):
    """Record rows [v_begin, v_end) of a column as a run of a cell (labels, its top's ``drop`` below
    the camera and its ``face`` depth: the values ``_fill`` uses); returns the column's run count.

    The run is merged into the column's last run (the rows just below, v_end = its v0) when it is
    the same surface seen the same way: the same labels and top, and every new row on the top plane
    at a depth ``drop / yn`` that is not below the new cell's face; the last run's face is nearer,
    so its depth formula gives the new rows the same depths, bit for bit (flat ground seen over
    many cells becomes one run)."""
    if n_runs > 0:
        last = base + n_runs - 1
        if (
            run_drop[last] == drop
            and run_terrain[last] == label
            and run_object[last] == obj
            and yn[v_begin] > 0.0
            and drop > yn[v_end - 1] * face  # the largest slope of the new rows: the nearest row
            and drop * inv_yn[v_end - 1] >= face
        ):
            run_v0[last] = v_begin
            return n_runs
    index = base + n_runs
    run_v0[index] = v_begin
    run_v1[index] = v_end
    run_terrain[index] = label
    run_object[index] = obj
    run_depth_face[index] = face
    run_drop[index] = drop
    return n_runs + 1


def _paint_runs(
    frame: RunFrame, depth: NDArray[np.float32], terrain: NDArray[np.uint8], object_id: NDArray[np.int32]
) -> None:
    _paint_kernel(
        frame.first,
        frame.end,
        frame.v0,
        frame.v1,
        frame.run_terrain,
        frame.run_object,
        frame.depth_face,
        frame.drop,
        frame.sky_rows,
        frame.yn,
        frame.inv_yn,
        depth,
        terrain,
        object_id,
    )


@numba.njit(cache=True)
def _paint_kernel(
    first,
    end,
    v0,
    v1,
    run_terrain,
    run_object,
    depth_face,
    drop,
    sky_rows,
    yn,
    inv_yn,
    depth,
    terrain,
    object_id,
):
    """The pixel arrays of a run frame: each run's rows with ``_fill``'s depth, sky above them."""
    for u in range(first.size):
        for i in range(first[u], end[u]):
            for v in range(v0[i], v1[i]):
                depth[v, u] = run_depth_m(v, drop[i], depth_face[i], yn, inv_yn)
                terrain[v, u] = run_terrain[i]
                object_id[v, u] = run_object[i]
    for u in range(sky_rows.size):
        for v in range(sky_rows[u]):
            depth[v, u] = np.inf
            terrain[v, u] = SKY
            object_id[v, u] = -1


@numba.njit(cache=True, inline="always")
def run_depth_m(v, drop, face, yn, inv_yn):
    """Row v's z-depth in a run (float64, before the frame's float32): the top plane at
    ``drop / yn[v]`` (not nearer than the face) where the row's ray is above the top at the cell's
    entry, else the front face at ``face``; ``_fill``'s arithmetic, so the two agree bit for bit."""
    slope = yn[v]
    if slope > 0.0 and drop > slope * face:
        return max(drop * inv_yn[v], face)
    return face


@numba.njit(cache=True, inline="always")
def _block_may_fill(view, block_top_m, r_in, r_exit, slope_ca):
    """Whether a cell of a block that the ray crosses between ``r_in`` and ``r_exit`` may pass the
    cell pre-test (a superset): with the block's tallest top ``block_top_m``, at the larger of the thresholds
    slope_ca * r at the two ends (a cell's lies between them); margins far above float rounding."""
    r_exit = r_exit * (1.0 + 1e-9) + 1e-6
    drop = view.z - block_top_m
    return drop <= max(slope_ca * r_in, slope_ca * r_exit) + 1e-6


@numba.njit(cache=True, inline="always")
def _steps_until(t_first, t_delta, n, most, t, inclusive):
    """How many of the next ``most`` boundaries of an axis, t_first + (n + j) t_delta for
    j = 0, 1, ..., are crossed at or before t (``inclusive``) or before it: the DDA's steps on that
    axis before its step at t on the other one. An estimate by division, made exact by comparing."""
    if most <= 0:
        return 0
    j = 0
    if t_delta < 1e29:
        j = min(max(math.floor((t - t_first) / t_delta) - n, 0), most)
    while j > 0 and not _crossed(t_first + (n + j - 1) * t_delta, t, inclusive):
        j -= 1
    while j < most and _crossed(t_first + (n + j) * t_delta, t, inclusive):
        j += 1
    return j


@numba.njit(cache=True, inline="always")
def _crossed(boundary, t, inclusive):
    return boundary <= t if inclusive else boundary < t


@numba.njit(cache=True, inline="always")
def _clip(origin, size, position, direction, t0, t1):
    """Slab clip (Liang-Barsky) of the ray interval [t0, t1] to [origin, origin + size) on one axis.

    Returns (t0, t1, entered): ``entered`` is True when this slab moved t0 (the ray enters here)."""
    if abs(direction) < 1e-12:
        if position < origin or position >= origin + size:
            return 1.0, 0.0, False
        return t0, t1, False
    ta = (origin - position) / direction
    tb = (origin + size - position) / direction
    if ta > tb:
        ta, tb = tb, ta
    return max(t0, ta), min(t1, tb), ta > t0


@numba.njit(cache=True, inline="always")
def _dda_axis(position, direction, index, cell_m):
    """(step, t_delta, t_next) of Amanatides & Woo on one axis, t in metres along the unit ray."""
    if direction > 1e-12:
        return 1, cell_m / direction, ((index + 1) * cell_m - position) / direction
    if direction < -1e-12:
        return -1, -cell_m / direction, (index * cell_m - position) / direction
    return 0, _BIG, _BIG


@numba.njit(cache=True, inline="always")
def _first_row(drop, r_in, r_out, view, cos_a, height):
    """Topmost row whose pixel centre sees a solid column ``drop`` below the camera over [r_in, r_out].

    Row v sees it iff v + 0.5 >= min(row(top, r_in), row(top, r_out)),
    row(h, r) = cy - fy * (h - cam_z) / (r * cos(alpha))."""
    r_near = max(r_in, 1e-6)
    # the smaller of drop / (r cos_a) at the two ends, with one division: rounded products and
    # quotients are monotone, so it is at the far end for a top below the camera, else the near
    yn_min = drop / ((max(r_out, r_near) if drop >= 0.0 else r_near) * cos_a)
    v = view.cy + view.fy * yn_min - 0.5
    if v <= 0.0:
        return 0
    if v >= height:
        return height
    return math.ceil(v)


@numba.njit(cache=True, inline="always")
def _thresholds(ybuf, view, max_top_m, cos_a, t_end, yn):
    """(slope_ca, t_stop) for the y-buffer ``ybuf`` (1 <= ybuf <= H).

    A cell whose top is ``drop`` below the camera can fill row ybuf - 1 iff
    drop / r <= slope_ca = (ybuf - 0.5 - cy) / fy * cos(alpha) at its nearer (drop < 0) or farther
    (drop > 0) distance r; (ybuf - 0.5 - cy) / fy is ``yn[ybuf - 1]``, the same float (v + 0.5 is
    exact), read instead of divided. ``t_stop``: beyond it no cell (top <= max_top_m) can, so the
    column ends."""
    slope_ca = yn[ybuf - 1] * cos_a
    drop = view.z - max_top_m
    if slope_ca >= 0.0:
        return slope_ca, t_end  # rows below the horizon: far flat ground can still fill them
    if drop >= 0.0:
        return slope_ca, -1.0  # all tops are below the camera and the y-buffer is above the horizon
    return slope_ca, min(t_end, drop / slope_ca * (1.0 + 1e-9) + 1e-9)


@numba.njit(cache=True, inline="always")
def _texture(row, col):
    """Deterministic per-cell brightness factor in [1 - TEXTURE_AMPLITUDE, 1 + TEXTURE_AMPLITUDE]."""
    h = (row * 374761393 + col * 668265263) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    h = h ^ (h >> 16)
    return 1.0 + TEXTURE_AMPLITUDE * ((h & 0xFFFF) / 32767.5 - 1.0)


@numba.njit(cache=True)
def _fill(u, v_begin, v_end, cell, row, col, face, r_in, cos_a, grid, view, tables, out):
    """Write rows [v_begin, v_end) of column u: depth, labels and shaded, hazy colour of one cell.

    A pixel whose ray is above the top at r_in meets the top plane inside the cell, at z-depth
    (cam_z - top) / yn; the others hit the vertical front face at r_in, z-depth r_in * cos(alpha)."""
    label = grid.terrain[cell]
    obj = grid.object_id[cell]
    palette = tables.object_rgb if obj >= 0 else tables.terrain_rgb
    index = obj if obj >= 0 else label
    base_r, base_g, base_b = palette[index, 0], palette[index, 1], palette[index, 2]
    texture = _texture(row, col)
    face_shade = 1.0 if face == _TOP else (FACE_SHADE_X if face == _FACE_X else FACE_SHADE_Y)
    drop = view.z - grid.top_m[cell]
    depth_face = r_in * cos_a
    haze_per_depth = HAZE_SAMPLES_PER_M / cos_a
    last = tables.haze.size - 1
    colour = out.rgb.shape[0] > 0  # else depth and labels only
    for v in range(v_begin, v_end):
        slope = tables.yn[v]
        if slope > 0.0 and drop > slope * depth_face:
            depth = max(drop * tables.inv_yn[v], depth_face)
            shade = texture
        else:
            depth = depth_face
            shade = texture * face_shade
        out.depth_m[v, u] = depth
        out.terrain[v, u] = label
        out.object_id[v, u] = obj
        if not colour:
            continue
        fog = tables.haze[min(int(depth * haze_per_depth), last)]
        keep = shade * (1.0 - fog)
        out.rgb[v, u, 0] = _to_u8(base_r * keep + SKY_HORIZON_RGB[0] * fog)
        out.rgb[v, u, 1] = _to_u8(base_g * keep + SKY_HORIZON_RGB[1] * fog)
        out.rgb[v, u, 2] = _to_u8(base_b * keep + SKY_HORIZON_RGB[2] * fog)


@numba.njit(cache=True, inline="always")
def _to_u8(value):
    return np.uint8(min(max(value + 0.5, 0.0), 255.0))
