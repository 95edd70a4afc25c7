"""Scene generators: the *Wild* and *Suburban* outdoor worlds (paper Sec. IV-A, docs/paper.md section 3).

Both scenes are square ``World`` rasters with the origin at the south-west corner, deterministic in
(name, seed, size_m, cell_m). Each holds exactly three points of interest (kind ``"poi"``, the episode
goals: 1.5-3.5 m wide, 2-4 m tall, a paved or dirt plaza around them), distractors that share a word
or a colour with a goal (kind ``"distractor"``), and named route landmarks (kind ``"landmark"``) an
instruction can mention. Solid landmarks (buildings, bridge decks) own their cells in ``object_id``;
area landmarks (woods, lawn, lake, roads) keep ``object_id`` -1 and are represented by a position at
their centroid. Every other solid box is an object too: kind ``"building"`` (houses, garages, the log
cabin) and, in Wild, kind ``"rock"`` (solid rocks, BUILDING class: ``Terrain`` has no rock class).
Trees, bushes and curbs are terrain columns without objects. Object names are unique in a scene.

*Wild* (what makes it hard: sparse distant targets, occlusion, detours)
    A river runs south to north through the middle and can be crossed only on three bridges; a lake
    lies east of it; forests of tree columns of varied height (dense in "the woods"), gentle hills
    and a hill with the stone watchtower; two wide rocky (ROUGH) areas that the wheeled robot must
    go around, with solid rocks; grass meadows. A network of 3.5 m dirt paths joins every region, the
    three goals, the bridges and a paved trailhead parking, so the wheeled Scout Mini can do every
    episode while the legged Go1 may also cut across rough ground.

*Suburban* (structured roads with continuous cues, local traversability challenges)
    A grid of straight paved roads (6-10 m; "main road" and "oak avenue" the widest) with 3 m
    sidewalks behind a 0.5 m curb line that has 4 m ramps at every corner and every 35-50 m, blocks
    of buildings (6-25 m tall) behind lawns with street trees, hedges with narrow gaps and 1.5-2.5 m
    passages between buildings; special blocks: the campus ("teaching building", "the lawn"), the
    library, the post office with its parking lot, the museum, a park with a pond and a footbridge,
    and a construction site (ROUGH).

The goals stand on reachable ground: every goal has a cell within 2.5 m of its ``position_m`` that
both platforms may occupy (after eroding by the robot radius, as ``taric.sim.routes`` does), and all
of those lie in the largest connected region of the wheeled robot's enterable terrain.

``load_scene`` caches a generated world as an uncompressed .npz whose file name encodes the scene,
seed, size, cell size and ``GENERATOR_VERSION`` (bump it whenever the output of a generator changes).

Needs numpy and scipy (``scipy.ndimage`` for a distance transform).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import pickle
import zipfile
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from taric.sim.world import NO_OBJECT, PLATFORMS, TERRAIN, Terrain, World, WorldObject

__all__ = [
    "DEFAULT_CACHE_DIR",
    "GENERATOR_VERSION",
    "SCENES",
    "enterable_component",
    "load_scene",
    "make_scene",
    "scene_cache_path",
]

SCENES = ("wild", "suburban")
GENERATOR_VERSION = 7
"""Bump on any change of a generator's output: it is part of the cache file name."""
DEFAULT_CACHE_DIR = Path("~/.cache/taric/scenes")
MIN_SIZE_M = 600.0
"""Smallest scene that holds the layouts (their features have fixed sizes in metres)."""

RGB = tuple[int, int, int]
RED: RGB = (200, 35, 30)
BLUE: RGB = (35, 80, 200)
YELLOW: RGB = (240, 200, 40)
WOOD: RGB = (150, 105, 60)
STONE: RGB = (150, 148, 140)
_ROCK: RGB = (118, 112, 104)
_FACADES: tuple[RGB, ...] = (
    (196, 186, 168),
    (176, 170, 160),
    (205, 198, 182),
    (160, 150, 140),
    (188, 172, 150),
)

_FLAT_SOLID_KEEP = (Terrain.WATER, Terrain.BRIDGE, Terrain.DIRT, Terrain.PAVED, Terrain.BUILDING)
"""Classes a clearing or an object footprint must not overwrite."""


# -- public API ------------------------------------------------------------------------------------


def make_scene(name: str, seed: int = 0, *, size_m: float = 1600.0, cell_m: float = 0.5) -> World:
    """Generate scene ``name`` ("wild" or "suburban"): a ``size_m`` square of ``cell_m`` cells.

    Deterministic in (name, seed, size_m, cell_m); ~1-2 s at the default 1.6 km x 0.5 m.
    """
    _check_args(name, seed, size_m, cell_m)
    rng = np.random.default_rng(
        [zlib.crc32(name.encode()), int(seed), round(size_m * 1000), round(cell_m * 1000)]
    )
    canvas = _Canvas(size_m, cell_m)
    (_build_wild if name == "wild" else _build_suburban)(canvas, rng)
    return _fence(canvas.to_world(name, int(seed)))


BORDER_M = 2.0
"""Width of the boundary: a tree line around Wild, a 3 m wall around Suburban."""


def _fence(world: World) -> World:
    """Close the world with a visible, solid boundary so that no robot can drive off the map unseen."""
    border = max(1, round(BORDER_M / world.cell_m))
    ring = np.zeros(world.shape, dtype=bool)
    ring[:border, :] = ring[-border:, :] = ring[:, :border] = ring[:, -border:] = True
    kind = Terrain.TREE if world.name == "wild" else Terrain.BUILDING
    height_m = 8.0 if kind == Terrain.TREE else 3.0
    world.terrain[ring] = kind
    world.top_m[ring] = world.ground_m[ring] + height_m
    world.object_id[ring] = -1
    if kind == Terrain.BUILDING:  # every building cell belongs to an object
        centre = (world.origin_m[0] + world.size_m[0] / 2, world.origin_m[1] + world.size_m[1] / 2, 1.5)
        world.objects.append(
            WorldObject("boundary wall", "boundary", centre, TERRAIN[kind].colour, ("wall",))
        )
        world.object_id[ring] = len(world.objects) - 1
    return world


def scene_cache_path(
    name: str,
    seed: int = 0,
    *,
    cache_dir: str | Path | None = None,
    size_m: float = 1600.0,
    cell_m: float = 0.5,
) -> Path:
    """Where ``load_scene`` keeps this scene: the name encodes every input and the generator version."""
    _check_args(name, seed, size_m, cell_m)
    directory = Path(cache_dir if cache_dir is not None else DEFAULT_CACHE_DIR).expanduser()
    size, cell = (np.format_float_positional(float(v), trim="-") for v in (size_m, cell_m))
    return directory / f"{name}-seed{int(seed)}-size{size}m-cell{cell}m-v{GENERATOR_VERSION}.npz"


def load_scene(
    name: str,
    seed: int = 0,
    *,
    cache_dir: str | Path | None = None,
    size_m: float = 1600.0,
    cell_m: float = 0.5,
) -> World:
    """The scene from the cache (``DEFAULT_CACHE_DIR`` unless ``cache_dir``); generated and saved if missing.

    An unreadable cache file is regenerated; the file is written atomically (temporary file, rename).
    """
    path = scene_cache_path(name, seed, cache_dir=cache_dir, size_m=size_m, cell_m=cell_m)
    if path.is_file():
        try:
            return World.load(path)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, pickle.UnpicklingError):
            pass
    world = make_scene(name, seed, size_m=size_m, cell_m=cell_m)
    temporary = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")
    world.save(temporary)
    os.replace(temporary, path)
    return world


def enterable_component(world: World, platform: str) -> NDArray[np.bool_]:
    """Largest 4-connected region of the cells whose terrain ``platform`` can enter."""
    if platform not in PLATFORMS:
        raise ValueError(f"platform must be one of {sorted(PLATFORMS)}, actual value: {platform!r}")
    labels, count = ndimage.label(PLATFORMS[platform].can_enter()[world.terrain])
    if count == 0:
        return np.zeros(world.shape, dtype=bool)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return labels == int(np.argmax(sizes))


def _check_args(name: str, seed: int, size_m: float, cell_m: float) -> None:
    if name not in SCENES:
        raise ValueError(f"unknown scene {name!r}; valid scenes: {', '.join(SCENES)}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, actual value: {seed!r}")
    if not (math.isfinite(size_m) and size_m >= MIN_SIZE_M):
        raise ValueError(f"size_m must be >= {MIN_SIZE_M:g} m, actual value: {size_m}")
    if not (math.isfinite(cell_m) and 0.0 < cell_m <= 1.0):
        raise ValueError(f"cell_m must be in (0, 1] m, actual value: {cell_m}")


# -- the raster being built ------------------------------------------------------------------------


class _Canvas:
    """A square raster under construction; coordinates in metres, x east, y north, origin (0, 0)."""

    def __init__(self, size_m: float, cell_m: float) -> None:
        self.n = round(size_m / cell_m)
        self.cell_m = cell_m
        self.size_m = self.n * cell_m
        shape = (self.n, self.n)
        self.terrain = np.full(shape, Terrain.GRASS, dtype=np.uint8)
        self.ground_m = np.zeros(shape, dtype=np.float32)
        self.column_m = np.zeros(shape, dtype=np.float32)
        """Height of the solid column above the ground."""
        self.object_id = np.full(shape, NO_OBJECT, dtype=np.int32)
        self.objects: list[WorldObject] = []

    def to_world(self, name: str, seed: int) -> World:
        return World(
            name=name,
            seed=seed,
            cell_m=self.cell_m,
            origin_m=(0.0, 0.0),
            terrain=self.terrain,
            ground_m=self.ground_m,
            top_m=self.ground_m + self.column_m,
            object_id=self.object_id,
            objects=self.objects,
        )

    # indexing

    def rect(self, x0: float, y0: float, x1: float, y1: float) -> tuple[slice, slice]:
        """(rows, cols) slices of the cells whose centres lie in [x0, x1) x [y0, y1) (at least one)."""

        def span(lo: float, hi: float) -> slice:
            a = min(max(math.ceil(lo / self.cell_m - 0.5), 0), self.n)
            b = min(max(math.ceil(hi / self.cell_m - 0.5), a + 1 if hi > lo else a), self.n)
            return slice(a, b)

        return span(y0, y1), span(x0, x1)

    def box_rect(self, centre: ArrayLike, size: ArrayLike) -> tuple[slice, slice]:
        (cx, cy), (w, d) = np.asarray(centre, dtype=float), np.asarray(size, dtype=float)
        return self.rect(cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2)

    def coords(self, where: tuple[slice, slice]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Cell-centre x (1, cols) and y (rows, 1) of a rectangle, for broadcasting."""
        rows, cols = where
        x = (np.arange(cols.start, cols.stop) + 0.5) * self.cell_m
        y = (np.arange(rows.start, rows.stop) + 0.5) * self.cell_m
        return x[None, :], y[:, None]

    def disk_cells(
        self, centres: ArrayLike, radii_m: ArrayLike
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Flat indices of the cells whose centres lie within each disk, and the disk each belongs to."""
        centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2) / self.cell_m - 0.5
        radii = np.broadcast_to(np.asarray(radii_m, dtype=np.float64) / self.cell_m, (len(centres),))
        if len(centres) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        if len(centres) <= 4:
            return self._few_disk_cells(centres, radii)
        base = np.rint(centres).astype(np.int64)
        frac = centres - base
        reach = math.ceil(radii.max()) + 1
        cells, owners = [], []
        for dr in range(-reach, reach + 1):
            for dc in range(-reach, reach + 1):
                rows, cols = base[:, 1] + dr, base[:, 0] + dc
                ok = (dc - frac[:, 0]) ** 2 + (dr - frac[:, 1]) ** 2 <= radii**2
                ok &= (rows >= 0) & (rows < self.n) & (cols >= 0) & (cols < self.n)
                cells.append(rows[ok] * self.n + cols[ok])
                owners.append(np.nonzero(ok)[0])
        return np.concatenate(cells), np.concatenate(owners)

    def _few_disk_cells(
        self, centres: NDArray[np.float64], radii: NDArray[np.float64]
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """``disk_cells`` for a few (large) disks: one window each, centres in cell units."""
        cells, owners = [], []
        for i, ((cx, cy), r) in enumerate(zip(centres, radii, strict=True)):
            rows = np.arange(max(math.floor(cy - r), 0), min(math.ceil(cy + r) + 1, self.n))
            cols = np.arange(max(math.floor(cx - r), 0), min(math.ceil(cx + r) + 1, self.n))
            inside = (cols[None, :] - cx) ** 2 + (rows[:, None] - cy) ** 2 <= r**2
            rr, cc = np.nonzero(inside)
            cells.append(rows[rr] * self.n + cols[cc])
            owners.append(np.full(len(rr), i, dtype=np.int64))
        return np.concatenate(cells), np.concatenate(owners)

    # painting

    def paint(self, where, terrain: Terrain, column_m: float | None = None, obj: int = NO_OBJECT) -> None:
        """Set the class of the cells at a numpy index; the column defaults to the class height."""
        self.terrain[where] = terrain
        self.column_m[where] = TERRAIN[terrain].height_m if column_m is None else column_m
        self.object_id[where] = obj

    def paint_flat(
        self, cells: NDArray[np.int64], terrain: Terrain, keep: Sequence[Terrain] = (), obj: int = NO_OBJECT
    ) -> NDArray[np.int64]:
        """Paint flat cell indices except those whose class is in ``keep``; returns the painted ones."""
        if len(keep):
            cells = cells[~np.isin(self.terrain.ravel()[cells], np.asarray(keep, dtype=np.uint8))]
        self.terrain.ravel()[cells] = terrain
        self.column_m.ravel()[cells] = TERRAIN[terrain].height_m
        self.object_id.ravel()[cells] = obj
        return cells

    def paint_disks(
        self, centres: ArrayLike, radii_m: ArrayLike, terrain: Terrain, keep: Sequence[Terrain] = ()
    ) -> None:
        self.paint_flat(self.disk_cells(centres, radii_m)[0], terrain, keep)

    def paint_columns(
        self, centres: ArrayLike, radii_m: ArrayLike, heights_m: ArrayLike, terrain: Terrain, only: Terrain
    ) -> None:
        """Disks of ``terrain`` with per-disk column heights (the tallest wins), on ``only`` cells."""
        cells, owners = self.disk_cells(centres, radii_m)
        ok = self.terrain.ravel()[cells] == only
        cells, owners = cells[ok], owners[ok]
        self.terrain.ravel()[cells] = terrain
        self.object_id.ravel()[cells] = NO_OBJECT
        column = self.column_m.ravel()
        column[cells] = 0.0
        np.maximum.at(column, cells, np.asarray(heights_m, dtype=np.float32)[owners])

    def paint_path(
        self, points: ArrayLike, width_m: float, terrain: Terrain, keep: Sequence[Terrain] = (Terrain.WATER,)
    ) -> None:
        dense = _densify(np.asarray(points, dtype=np.float64), self.cell_m / 2)
        self.paint_disks(dense, width_m / 2, terrain, keep)

    def clear(self, centre: ArrayLike, radius_m: float, to: Terrain = Terrain.GRASS) -> None:
        """Turn a disk into open ground, sparing water, paths, bridges and buildings."""
        self.paint_disks(centre, radius_m, to, keep=_FLAT_SOLID_KEEP)

    def free(self, where: tuple[slice, slice], allowed: Sequence[Terrain] = (Terrain.GRASS,)) -> bool:
        """Whether a rectangle lies inside the grid, on ``allowed`` classes, with no object."""
        rows, cols = where
        if rows.stop - rows.start < 1 or cols.stop - cols.start < 1:
            return False
        if rows.start == 0 or cols.start == 0 or rows.stop == self.n or cols.stop == self.n:
            return False
        return bool(
            np.isin(self.terrain[where], np.asarray(allowed, dtype=np.uint8)).all()
            and (self.object_id[where] == NO_OBJECT).all()
        )

    # objects

    def ground_at(self, x: float, y: float) -> float:
        row = min(max(int(y / self.cell_m), 0), self.n - 1)
        col = min(max(int(x / self.cell_m), 0), self.n - 1)
        return float(self.ground_m[row, col])

    def register(
        self,
        name: str,
        kind: str,
        xy: ArrayLike,
        colour: RGB,
        words: Sequence[str],
        height_m: float = 0.0,
        part_of: int = -1,
    ) -> int:
        """Add an object whose position is ``xy`` at half its height above the ground; its index."""
        x, y = (float(v) for v in np.asarray(xy, dtype=float)[:2])
        z = self.ground_at(x, y) + height_m / 2
        self.objects.append(WorldObject(name, kind, (x, y, z), colour, tuple(words), part_of))
        return len(self.objects) - 1

    def solid(
        self,
        name: str,
        kind: str,
        centre: ArrayLike,
        size: ArrayLike,
        height_m: float,
        colour: RGB,
        words: Sequence[str] = (),
        *,
        part_of: int = -1,
        goal_point: ArrayLike | None = None,
    ) -> int:
        """A solid box (BUILDING class) owned by a new object; its index. The object's position is
        ``goal_point`` (x, y) when given (the approach point in front of a large goal's entrance
        face), else the box's centre, at half its height."""
        index = self.register(
            name, kind, centre if goal_point is None else goal_point, colour, words, height_m, part_of
        )
        self.paint(self.box_rect(centre, size), Terrain.BUILDING, height_m, index)
        return index

    def solid_part(self, index: int, centre: ArrayLike, size: ArrayLike, height_m: float) -> None:
        """Another box of object ``index`` (a steeple on a chapel, a sign pole by a canopy)."""
        self.paint(self.box_rect(centre, size), Terrain.BUILDING, height_m, index)

    def area_landmark(self, name: str, mask_where, mask: NDArray[np.bool_], words: Sequence[str]) -> int:
        """A named area (kind "area": no cells of its own, so never an instruction's landmark) at
        the centroid of ``mask`` inside the rectangle ``mask_where``."""
        x, y = self.coords(mask_where)
        total = max(int(mask.sum()), 1)
        cx = float((np.broadcast_to(x, mask.shape) * mask).sum() / total)
        cy = float((np.broadcast_to(y, mask.shape) * mask).sum() / total)
        return self.register(name, "area", (cx, cy), TERRAIN[Terrain.GRASS].colour, words)


# -- geometry and noise helpers --------------------------------------------------------------------


def _densify(points: NDArray[np.float64], step_m: float) -> NDArray[np.float64]:
    """Points every ``step_m`` along a polyline (its vertices included)."""
    if len(points) < 2:
        return points.reshape(-1, 2)
    seg = np.diff(points, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    along = np.concatenate([[0.0], np.cumsum(length)])
    samples = np.union1d(np.arange(0.0, along[-1], step_m), along)
    return np.stack([np.interp(samples, along, points[:, i]) for i in (0, 1)], axis=-1)


def _point_along(points: NDArray[np.float64], t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Point at arc-length fraction ``t`` of a polyline and the unit normal to its left there."""
    seg = np.diff(points, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    along = np.concatenate([[0.0], np.cumsum(length)])
    s = t * along[-1]
    i = int(np.clip(np.searchsorted(along, s) - 1, 0, len(seg) - 1))
    point = points[i] + seg[i] * (s - along[i]) / max(length[i], 1e-9)
    tangent = seg[i] / max(length[i], 1e-9)
    return point, np.array([-tangent[1], tangent[0]])


def _meander(
    rng: np.random.Generator, a: ArrayLike, b: ArrayLike, wiggle: float = 0.04
) -> NDArray[np.float64]:
    """A gently winding polyline from ``a`` to ``b`` (sideways offsets up to ``wiggle`` of its length)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    t = np.linspace(0.0, 1.0, 25)
    direction = b - a
    length = float(np.hypot(*direction))
    normal = np.array([-direction[1], direction[0]]) / max(length, 1e-9)
    f1, f2 = rng.uniform(0.6, 1.4), rng.uniform(1.8, 3.0)
    p1, p2 = rng.uniform(0, 2 * np.pi, 2)
    offset = (
        wiggle
        * length
        * np.sin(np.pi * t)
        * (0.65 * np.sin(2 * np.pi * f1 * t + p1) + 0.35 * np.sin(2 * np.pi * f2 * t + p2))
    )
    return a + t[:, None] * direction + offset[:, None] * normal


def _legs(rng: np.random.Generator, a: ArrayLike, b: ArrayLike, leg_m: float = 160.0) -> NDArray[np.float64]:
    """A polyline of straight legs of about ``leg_m`` from ``a`` to ``b``, each inner vertex moved
    sideways by up to 8 % of a leg (turns of up to ~10 deg)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    direction = b - a
    length = float(np.hypot(*direction))
    n = max(1, round(length / leg_m))
    t = np.linspace(0.0, 1.0, n + 1)
    normal = np.array([-direction[1], direction[0]]) / max(length, 1e-9)
    offset = rng.uniform(-0.08, 0.08, n + 1) * length / n
    offset[[0, -1]] = 0.0
    return a + t[:, None] * direction + offset[:, None] * normal


def _bspline_basis(n_out: int, n_knots: int, step: float) -> NDArray[np.float32]:
    """(n_out, n_knots) cubic B-spline weights; knot j sits at output cell (j - 1.5) * step - 0.5."""
    u = (np.arange(n_out) + 0.5) / step + 1.5
    d = np.abs(u[:, None] - np.arange(n_knots)[None, :])
    w = np.where(d < 1.0, 2.0 / 3.0 - d**2 + 0.5 * d**3, np.where(d < 2.0, (2.0 - d) ** 3 / 6.0, 0.0))
    return w.astype(np.float32)


def _upsample(knots: NDArray[np.float32], n: int, step: float) -> NDArray[np.float32]:
    """A smooth (C2) n x n field through a knot grid spaced ``step`` cells (separable B-spline)."""
    basis = _bspline_basis(n, knots.shape[0], step)
    return basis @ knots.astype(np.float32) @ basis.T


def _n_knots(n: int, step: float) -> int:
    return math.ceil(n / step) + 4


def _noise(rng: np.random.Generator, c: _Canvas, feature_m: float) -> NDArray[np.float32]:
    """Smooth noise, blobs about ``feature_m`` across, of zero mean and about unit variance.

    The knots are i.i.d. N(0, 1); a cubic B-spline surface through them has variance
    (int B^2)^2 = (151/315)^2 on average, so dividing by 151/315 makes it ~1 at every scene size.
    """
    step = feature_m / c.cell_m / 2
    k = _n_knots(c.n, step)
    return _upsample(rng.standard_normal((k, k)).astype(np.float32), c.n, step) / np.float32(151 / 315)


def _bump(c: _Canvas, centre: NDArray[np.float64], radius_m: float) -> NDArray[np.float32]:
    """exp(-d^2 / (2 r^2)) over the whole raster, d the distance to ``centre``."""
    x = ((np.arange(c.n) + 0.5) * c.cell_m).astype(np.float32)
    gx = np.exp(-((x - np.float32(centre[0])) ** 2) / np.float32(2 * radius_m**2))
    gy = np.exp(-((x - np.float32(centre[1])) ** 2) / np.float32(2 * radius_m**2))
    return gy[:, None] * gx[None, :]


def _jittered_grid(rng: np.random.Generator, size_m: float, spacing_m: float) -> NDArray[np.float64]:
    """One random point per ``spacing_m`` square over the scene, (N, 2)."""
    k = int(size_m // spacing_m)
    corner = np.stack(np.meshgrid(np.arange(k), np.arange(k)), axis=-1).reshape(-1, 2) * spacing_m
    return corner + rng.uniform(0.0, spacing_m, corner.shape)


def _sample_at(c: _Canvas, field: NDArray[np.float32], points: NDArray[np.float64]) -> NDArray[np.float32]:
    idx = np.clip((points / c.cell_m).astype(np.int64), 0, c.n - 1)
    return field[idx[:, 1], idx[:, 0]]


def _smoothstep(t: NDArray) -> NDArray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


# -- Wild ------------------------------------------------------------------------------------------

#: Path network nodes, as fractions of the scene size (jittered per seed). "w*" west of the river.
_WILD_NODES = {
    "cabin": (0.14, 0.78),
    "wn": (0.30, 0.86),
    "wm": (0.30, 0.55),
    "ws": (0.30, 0.18),
    "trailhead": (0.10, 0.12),
    "en": (0.68, 0.86),
    "tower": (0.84, 0.87),
    "em": (0.64, 0.48),
    "es": (0.66, 0.16),
    "pavilion": (0.88, 0.14),
}
_WILD_EDGES = (
    ("cabin", "wn"), ("cabin", "wm"), ("wn", "wm"), ("wm", "ws"), ("ws", "trailhead"),
    ("trailhead", "wm"), ("en", "tower"), ("en", "em"), ("em", "tower"), ("em", "es"),
    ("es", "pavilion"),
)  # fmt: skip
_LEG_M = 160.0
"""Wild paths run in straight legs of about this length with small turns between them (a forest
track is cut straight between bends), so that what stands at a bend is seen down the leg."""
#: (name, colour, words, west node, east node): the only river crossings.
_WILD_BRIDGES = (
    ("wooden footbridge", WOOD, ("wooden", "footbridge", "bridge"), "wn", "en"),
    ("stone bridge", STONE, ("stone", "bridge"), "wm", "em"),
    ("iron bridge", (90, 90, 96), ("iron", "bridge"), "ws", "es"),
)
_PATH_WIDTH_M = 3.5
_VERGE_M = 2.0
"""Width of the tree- and shrub-free grass verge on each side of a Wild path."""
_BRIDGE_WIDTH_M = 5.0
_RIVER_MAX_HALF_WIDTH_M = 11.0


@dataclass(frozen=True)
class _River:
    """Centre line x(y) and half width per row of cells."""

    x_m: NDArray[np.float64]
    half_width_m: NDArray[np.float64]

    def at(self, c: _Canvas, y_m: float) -> tuple[float, float]:
        row = min(max(int(y_m / c.cell_m), 0), c.n - 1)
        return float(self.x_m[row]), float(self.half_width_m[row])


def _build_wild(c: _Canvas, rng: np.random.Generator) -> None:
    s = c.size_m
    nodes = {k: np.array(v) * s + rng.uniform(-0.015, 0.015, 2) * s for k, v in _WILD_NODES.items()}
    river = _wild_river(c, rng)
    lake_where, lake = _wild_lake(c, rng, np.array([0.82, 0.6]) * s, np.array([0.075, 0.06]) * s)
    water = _river_mask(c, river)
    water[lake_where] |= lake
    _wild_ground(c, rng, water, nodes["tower"])
    rocks = {"the rocks": np.array([0.80, 0.32]) * s, "boulder field": np.array([0.13, 0.42]) * s}
    rough = _wild_rough(c, rng, list(rocks.values()), water)
    _wild_vegetation(c, rng, nodes, lake_where, rough | water)
    c.paint(water, Terrain.WATER)
    paths = _wild_paths(c, rng, nodes, river)
    _wild_solid_rocks(c, rng)
    _wild_parking(c, nodes["trailhead"])
    _wild_pois(c, nodes)
    _wild_distractors(c, rng, nodes, paths, lake_where, lake)
    _wild_landmarks(c, nodes, river, paths, lake_where, lake, rocks)
    _tall_landmarks(c, rng, _wild_sites(nodes, paths), _WILD_TALL, min_spacing_m=50.0)


def _wild_river(c: _Canvas, rng: np.random.Generator) -> _River:
    y = (np.arange(c.n) + 0.5) * c.cell_m / c.size_m
    p = rng.uniform(0, 2 * np.pi, 3)
    x = c.size_m * (
        0.5 + 0.045 * np.sin(2 * np.pi * 1.1 * y + p[0]) + 0.015 * np.sin(2 * np.pi * 2.7 * y + p[1])
    )
    half = 9.0 + 2.0 * np.sin(2 * np.pi * 1.7 * y + p[2])
    return _River(x_m=x, half_width_m=half)


def _river_mask(c: _Canvas, river: _River) -> NDArray[np.bool_]:
    x = ((np.arange(c.n) + 0.5) * c.cell_m)[None, :]
    return np.abs(x - river.x_m[:, None]) < river.half_width_m[:, None]


def _wild_lake(
    c: _Canvas, rng: np.random.Generator, centre: NDArray[np.float64], radii: NDArray[np.float64]
) -> tuple[tuple[slice, slice], NDArray[np.bool_]]:
    """A wobbly ellipse: (rectangle, mask inside it)."""
    where = c.box_rect(centre, 2.8 * radii)
    x, y = c.coords(where)
    dx, dy = (x - centre[0]) / radii[0], (y - centre[1]) / radii[1]
    theta = np.arctan2(dy, dx)
    p = rng.uniform(0, 2 * np.pi, 3)
    edge = (
        1.0
        + 0.1 * np.sin(2 * theta + p[0])
        + 0.06 * np.sin(3 * theta + p[1])
        + 0.04 * np.sin(5 * theta + p[2])
    )
    return where, np.hypot(dx, dy) < edge


def _wild_ground(c: _Canvas, rng: np.random.Generator, water: NDArray[np.bool_], hilltop: NDArray) -> None:
    """Gentle relief (slopes < 15 %): rolling hills up to 12 m and "the hill" (+8 m), flat by the water."""
    step = 8.0 / c.cell_m
    k = _n_knots(c.n, step)
    knot_cells = np.clip(np.rint((np.arange(k) - 1.5) * step - 0.5), 0, c.n - 1).astype(np.int64)
    water_knots = water[np.ix_(knot_cells, knot_cells)]
    distance_m = ndimage.distance_transform_edt(~water_knots) * step * c.cell_m
    weight = _upsample(_smoothstep((distance_m - 16.0) / 220.0).astype(np.float32), c.n, step)
    hills = 12.0 * (1.0 - np.exp(-0.25 * np.maximum(_noise(rng, c, 420.0), 0.0) ** 2))
    hills += 8.0 * _bump(c, hilltop, 110.0)
    c.ground_m[:] = np.clip(weight, 0.0, 1.0) * hills


def _wild_rough(
    c: _Canvas, rng: np.random.Generator, centres: list[NDArray], water: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """Rocky ground: two wide areas (~120-150 m across) with ragged edges, plus small patches."""
    field = 0.35 * _noise(rng, c, 60.0)
    for centre in centres:
        field += 1.3 * _bump(c, centre, 0.05 * c.size_m + 25.0)
    patches = _noise(rng, c, 40.0) > 2.6
    rough = ((field > 0.75) | patches) & ~water
    c.paint(rough, Terrain.ROUGH)
    return rough


def _wild_vegetation(
    c: _Canvas, rng: np.random.Generator, nodes: dict, lake_where, blocked: NDArray[np.bool_]
) -> None:
    """Trees (6-18 m) by a density field, dense in "the woods"; shrubs at forest edges and meadows."""
    s = c.size_m
    density = 0.9 * _noise(rng, c, 160.0) + 0.15
    density += 2.2 * _bump(c, np.array([0.2, 0.68]) * s, 0.1 * s + 20.0)
    density -= 2.5 * _bump(c, np.array([0.8, 0.15]) * s, 0.08 * s + 20.0)  # the meadow
    density -= 3.0 * _bump(c, nodes["tower"], 40.0)  # the hilltop
    points = _jittered_grid(rng, s, 4.5)
    d = _sample_at(c, density, points)
    keep = rng.random(len(points)) < np.clip(0.6 * d, 0.01, 0.97)
    keep &= ~_sample_at(c, blocked.astype(np.float32), points).astype(bool)
    trees = points[keep]
    heights = rng.uniform(6.0, 18.0, len(trees))
    radii = 1.0 + 0.12 * heights + rng.uniform(-0.3, 0.3, len(trees))
    c.paint_columns(trees, radii, heights.astype(np.float32), Terrain.TREE, only=Terrain.GRASS)
    shrubs = _jittered_grid(rng, s, 9.0)
    ds = _sample_at(c, density, shrubs)
    shrubs = shrubs[rng.random(len(shrubs)) < np.clip(0.25 - 0.3 * np.abs(ds - 0.8), 0.03, 0.3)]
    c.paint_flat(
        c.disk_cells(shrubs, rng.uniform(0.6, 1.5, len(shrubs)))[0],
        Terrain.BUSH,
        keep=[t for t in Terrain if t != Terrain.GRASS],
    )


def _wild_solid_rocks(c: _Canvas, rng: np.random.Generator) -> None:
    """Solid rocks (1-3 m, 0.8-2.5 m tall) strewn over the rocky ground, 2 m clear of anything else
    (so never on or by a path), each a "rock" object."""
    points = _jittered_grid(rng, c.size_m, 14.0)
    rough = (c.terrain == Terrain.ROUGH).astype(np.float32)
    points = points[_sample_at(c, rough, points).astype(bool)]
    points = points[rng.random(len(points)) < 0.35]
    for i, (x, y) in enumerate(points):
        size = rng.uniform(1.0, 3.0, 2)
        if c.free(c.box_rect((x, y), size + 4.0), (Terrain.ROUGH,)):
            c.solid(f"rock {i}", "rock", (x, y), size, float(rng.uniform(0.8, 2.5)), _ROCK, ("rock",))


def _bridge_deck(c: _Canvas, river: _River, y_m: float) -> tuple[float, float]:
    """(west, east) x of a deck over the river at ``y_m`` reaching 3 m onto each bank."""
    half = _BRIDGE_WIDTH_M / 2
    rows = slice(*(min(max(int(v / c.cell_m), 0), c.n) for v in (y_m - half, y_m + half + c.cell_m)))
    west = float(np.min(river.x_m[rows] - river.half_width_m[rows])) - 3.0
    east = float(np.max(river.x_m[rows] + river.half_width_m[rows])) + 3.0
    return west, east


def _wild_paths(c: _Canvas, rng: np.random.Generator, nodes: dict, river: _River) -> dict[str, NDArray]:
    """Dirt paths between the nodes, across the three bridges and along the west bank; the polylines."""
    paths = {f"{a}-{b}": _legs(rng, nodes[a], nodes[b]) for a, b in _WILD_EDGES}
    decks = []
    for name, colour, words, west, east in _WILD_BRIDGES:
        y = float(nodes[west][1] + nodes[east][1]) / 2
        x0, x1 = _bridge_deck(c, river, y)
        paths[f"{west}-{name}"] = np.vstack([_meander(rng, nodes[west], (x0 - 30.0, y)), [(x0 + 1.0, y)]])
        paths[f"{name}-{east}"] = np.vstack([[(x1 - 1.0, y)], _meander(rng, (x1 + 30.0, y), nodes[east])])
        decks.append((name, colour, words, x0, x1, y))
    y_s, y_m = decks[2][5], decks[1][5]
    ys = np.linspace(y_s, y_m, 200)
    rows = np.clip((ys / c.cell_m).astype(np.int64), 0, c.n - 1)
    paths["river path"] = np.stack([river.x_m[rows] - _RIVER_MAX_HALF_WIDTH_M - 8.0, ys], axis=-1)
    spare = [t for t in Terrain if t not in (Terrain.TREE, Terrain.BUSH)]
    for points in paths.values():  # a maintained verge: no tree or shrub overhangs a path
        c.paint_path(points, _PATH_WIDTH_M + 2 * _VERGE_M, Terrain.GRASS, keep=spare)
    for points in paths.values():
        c.paint_path(points, _PATH_WIDTH_M, Terrain.DIRT)
    for name, colour, words, x0, x1, y in decks:
        index = c.register(name, "landmark", ((x0 + x1) / 2, y), colour, words)
        c.paint(c.rect(x0, y - _BRIDGE_WIDTH_M / 2, x1, y + _BRIDGE_WIDTH_M / 2), Terrain.BRIDGE, obj=index)
    return paths


def _wild_parking(c: _Canvas, centre: NDArray) -> None:
    where = c.box_rect(centre, (24.0, 14.0))
    c.paint(where, Terrain.PAVED)
    c.register("trailhead parking", "area", centre, TERRAIN[Terrain.PAVED].colour, ("trailhead", "parking"))


def _plaza(c: _Canvas, centre: NDArray, radius_m: float, terrain: Terrain = Terrain.DIRT) -> None:
    """Open, enterable ground around a goal: clears trees, shrubs and rough ground."""
    c.paint_disks(centre, radius_m, terrain, keep=(Terrain.WATER, Terrain.BRIDGE, Terrain.BUILDING))


def _wild_pois(c: _Canvas, nodes: dict) -> None:
    """The goals, each just north of a 10 m dirt plaza at the end of a path."""
    cabin, tower, pavilion = nodes["cabin"], nodes["tower"], nodes["pavilion"]
    for centre in (cabin, tower, pavilion):
        _plaza(c, centre, 12.0)
    lodge = c.solid(
        "log cabin",
        "building",
        cabin + np.array([0.0, 8.5]),
        (12.0, 8.0),
        7.0,
        (110, 75, 45),
        ("log", "cabin"),
    )
    c.solid(
        "red cabin door",
        "poi",
        cabin + np.array([0.0, 4.25]),
        (1.5, 0.5),
        2.2,
        RED,
        ("red", "cabin", "door"),
        part_of=lodge,
    )
    c.solid(
        "stone watchtower",
        "poi",
        tower + np.array([0.0, 6.5]),
        (6.0, 6.0),
        20.0,
        STONE,
        ("stone", "watchtower", "tower"),
        goal_point=tower + np.array([0.0, 3.0]),
    )
    c.solid(
        "wooden pavilion",
        "poi",
        pavilion + np.array([0.0, 7.0]),
        (12.0, 8.0),
        6.0,
        WOOD,
        ("wooden", "pavilion"),
        goal_point=pavilion + np.array([0.0, 2.5]),
    )


@dataclass(frozen=True)
class _Prop:
    """A small solid object to place: name, footprint (w, d), height, colour, words."""

    name: str
    size: tuple[float, float]
    height_m: float
    colour: RGB
    words: tuple[str, ...]


def _beside_path(
    c: _Canvas, rng: np.random.Generator, points: NDArray, t: float, prop: _Prop, clearing_m: float = 2.0
) -> int | None:
    """Place a distractor next to a path near arc fraction ``t`` in a small clearing; its index."""
    reach = _PATH_WIDTH_M / 2 + clearing_m + max(prop.size) / 2
    for attempt in range(24):
        point, normal = _point_along(points, float(np.clip(t + 0.03 * (attempt // 2), 0.02, 0.98)))
        centre = point + normal * reach * (1 if (attempt + int(rng.integers(2))) % 2 else -1)
        where = c.box_rect(centre, np.asarray(prop.size) + 2.0)
        if not c.free(where, (Terrain.GRASS, Terrain.TREE, Terrain.BUSH, Terrain.ROUGH)):
            continue
        c.clear(centre, max(prop.size) / 2 + clearing_m)
        return c.solid(prop.name, "distractor", centre, prop.size, prop.height_m, prop.colour, prop.words)
    return None


def _wild_distractors(
    c: _Canvas, rng: np.random.Generator, nodes: dict, paths: dict, lake_where, lake: NDArray[np.bool_]
) -> None:
    """Objects sharing a word or a colour with a goal, beside the paths and near the goals."""
    beside = (
        ("cabin-wm", 0.3, _Prop("wooden shed", (4.0, 3.0), 2.8, WOOD, ("wooden", "shed"))),
        ("cabin-wn", 0.85, _Prop("red trail marker", (0.4, 0.4), 1.4, RED, ("red", "trail", "marker"))),
        ("wn-wm", 0.5, _Prop("wooden lookout tower", (3.0, 3.0), 7.0, WOOD, ("wooden", "lookout", "tower"))),
        ("wm-ws", 0.05, _Prop("wooden signpost", (0.4, 0.4), 2.0, WOOD, ("wooden", "signpost", "sign"))),
        ("en-em", 0.4, _Prop("wooden bench", (1.8, 0.6), 0.9, WOOD, ("wooden", "bench"))),
        ("es-pavilion", 0.5, _Prop("stone cairn", (1.5, 1.5), 1.5, STONE, ("stone", "cairn"))),
        ("en-tower", 0.4, _Prop("stone wall", (10.0, 0.6), 1.2, STONE, ("stone", "wall"))),
        ("es-pavilion", 0.85, _Prop("brown wooden hut", (3.0, 2.5), 2.6, WOOD, ("brown", "wooden", "hut"))),
    )
    for path, t, prop in beside:
        index = _beside_path(c, rng, paths[path], t, prop)
        if index is not None and prop.name == "wooden shed":
            centre = np.asarray(c.objects[index].position_m[:2])
            door = _Prop("red shed door", (1.2, 0.5), 2.0, RED, ("red", "shed", "door"))
            c.solid(
                door.name,
                "distractor",
                centre - np.array([0.0, 1.75]),
                door.size,
                door.height_m,
                door.colour,
                door.words,
            )
    _lake_canoe(c, lake_where, lake)


def _lake_canoe(c: _Canvas, lake_where, lake: NDArray[np.bool_]) -> None:
    """A red canoe pulled up on the lake's west shore."""
    rows, cols = lake_where
    middle = lake.shape[0] // 2
    west = int(np.argmax(lake[middle])) + cols.start
    x = (west + 0.5) * c.cell_m - 4.0
    y = (rows.start + middle + 0.5) * c.cell_m
    c.clear((x, y), 4.0)
    c.solid("red canoe", "distractor", (x, y), (0.8, 4.0), 0.5, RED, ("red", "canoe", "boat"))


def _wild_landmarks(
    c: _Canvas, nodes: dict, river: _River, paths: dict, lake_where, lake: NDArray[np.bool_], rocks: dict
) -> None:
    s = c.size_m
    woods_where = c.box_rect(np.array([0.2, 0.68]) * s, (0.3 * s, 0.3 * s))
    c.area_landmark(
        "the woods", woods_where, c.terrain[woods_where] == Terrain.TREE, ("woods", "forest", "trees")
    )
    c.area_landmark("the lake", lake_where, lake, ("lake", "water"))
    for name, centre in rocks.items():
        where = c.box_rect(centre, (0.2 * s, 0.2 * s))
        c.area_landmark(name, where, c.terrain[where] == Terrain.ROUGH, (*name.split()[-2:], "rocks"))
    x, _ = river.at(c, s / 2)
    c.register("the river", "area", (x, s / 2), TERRAIN[Terrain.WATER].colour, ("river", "water"))
    middle = paths["river path"][len(paths["river path"]) // 2]
    c.register("river path", "area", middle, TERRAIN[Terrain.DIRT].colour, ("river", "path", "trail"))
    c.register(
        "the meadow",
        "area",
        np.array([0.8, 0.15]) * s,
        TERRAIN[Terrain.GRASS].colour,
        ("meadow", "field"),
    )
    c.register("the hill", "area", nodes["tower"], TERRAIN[Terrain.GRASS].colour, ("hill", "hilltop"))


@dataclass(frozen=True)
class _Tall:
    """A tall named landmark: name, footprint (w, d), height, colour, words, and an optional second
    box (offset from the centre (dx, dy), footprint, height) such as a chapel's steeple."""

    name: str
    size: tuple[float, float]
    height_m: float
    colour: RGB
    words: tuple[str, ...]
    extra: tuple[tuple[float, float], tuple[float, float], float] | None = None


#: Wild's landmarks, 65 candidates (about 55 fit at 50 m spacing on the 1.6 km scene), 7-40 m: buildings
#: in clearings (seen from the path close by and across meadows) and masts, towers and chimneys
#: taller than the 6-18 m trees (seen over the canopy): a countryside's farms, chapels, mills, masts
#: and follies, about one per 5 ha. No name shares a word with a goal ("red cabin door", "stone
#: watchtower", "wooden pavilion"), and no two names end in the same word except the two towers
#: (a name is matched whole or by its last two words).
_WILD_TALL = (
    _Tall("radio mast", (2.0, 2.0), 32.0, (205, 205, 210), ("radio", "mast")),
    _Tall(
        "chapel", (8.0, 14.0), 10.0, (230, 225, 215), ("chapel", "church"), ((0.0, -5.0), (3.0, 3.0), 22.0)
    ),
    _Tall("windmill", (7.0, 7.0), 17.0, (235, 230, 220), ("windmill",)),
    _Tall("grain silo", (6.0, 6.0), 20.0, (170, 175, 180), ("grain", "silo")),
    _Tall(
        "ranger station",
        (10.0, 8.0),
        8.0,
        (70, 110, 70),
        ("ranger", "station"),
        ((3.0, 2.0), (2.0, 2.0), 16.0),
    ),
    _Tall("wind turbine", (3.0, 3.0), 36.0, (240, 240, 240), ("wind", "turbine")),
    _Tall("brick chimney", (3.0, 3.0), 24.0, (150, 70, 50), ("brick", "chimney")),
    _Tall("old barn", (14.0, 10.0), 10.0, (140, 60, 45), ("old", "barn")),
    _Tall("power pylon", (4.0, 4.0), 28.0, (160, 160, 165), ("power", "pylon")),
    _Tall("observatory dome", (10.0, 10.0), 12.0, (235, 235, 235), ("observatory", "dome")),
    _Tall("obelisk", (3.0, 3.0), 18.0, (200, 195, 185), ("obelisk",)),
    _Tall("sawmill", (16.0, 10.0), 9.0, (110, 100, 90), ("sawmill",)),
    _Tall("ruined castle", (16.0, 16.0), 14.0, (140, 135, 125), ("ruined", "castle")),
    _Tall("lime kiln", (6.0, 6.0), 10.0, (215, 210, 195), ("lime", "kiln")),
    _Tall(
        "hunting lodge",
        (12.0, 10.0),
        9.0,
        (120, 85, 60),
        ("hunting", "lodge"),
        ((4.0, 3.0), (2.0, 2.0), 13.0),
    ),
    _Tall("farmhouse", (12.0, 9.0), 9.0, (225, 215, 190), ("farmhouse", "farm")),
    _Tall("oil derrick", (5.0, 5.0), 30.0, (90, 90, 95), ("oil", "derrick")),
    _Tall("dovecote", (5.0, 5.0), 9.0, (235, 230, 215), ("dovecote",)),
    _Tall("granary", (10.0, 8.0), 10.0, (190, 150, 90), ("granary",)),
    _Tall("totem pole", (3.0, 3.0), 12.0, (120, 100, 60), ("totem", "pole")),
    _Tall("memorial cross", (3.0, 3.0), 10.0, (245, 245, 245), ("memorial", "cross")),
    _Tall("signal beacon", (3.0, 3.0), 16.0, (230, 120, 30), ("signal", "beacon")),
    _Tall("cell antenna", (3.0, 3.0), 40.0, (180, 180, 185), ("cell", "antenna")),
    _Tall("hermitage", (8.0, 8.0), 8.0, (200, 190, 170), ("hermitage",)),
    _Tall("monastery", (20.0, 14.0), 14.0, (215, 200, 170), ("monastery",), ((6.0, 0.0), (4.0, 4.0), 24.0)),
    _Tall("manor house", (18.0, 12.0), 13.0, (200, 180, 150), ("manor", "house")),
    _Tall("quarry crane", (4.0, 4.0), 32.0, (220, 180, 40), ("quarry", "crane")),
    _Tall("pagoda", (8.0, 8.0), 18.0, (70, 100, 80), ("pagoda",)),
    _Tall("mausoleum", (8.0, 8.0), 9.0, (190, 190, 185), ("mausoleum",)),
    _Tall("forge", (8.0, 6.0), 7.0, (100, 80, 70), ("forge", "smithy"), ((2.0, 1.0), (1.5, 1.5), 14.0)),
    _Tall("bell tower", (4.0, 4.0), 22.0, (215, 205, 180), ("bell", "tower")),
    _Tall("watermill", (10.0, 8.0), 9.0, (205, 200, 185), ("watermill",)),
    _Tall("firehouse", (12.0, 10.0), 8.0, (230, 200, 60), ("firehouse",), ((4.0, 3.0), (3.0, 3.0), 15.0)),
    _Tall("clock tower", (4.0, 4.0), 20.0, (235, 225, 200), ("clock", "tower")),
    _Tall("schoolhouse", (12.0, 9.0), 8.0, (240, 235, 220), ("schoolhouse", "school")),
    _Tall("greenhouse", (14.0, 8.0), 7.0, (200, 230, 215), ("greenhouse",)),
    _Tall("cider mill", (10.0, 8.0), 9.0, (215, 190, 120), ("cider", "mill")),
    _Tall("bandstand", (7.0, 7.0), 7.0, (245, 245, 240), ("bandstand",)),
    _Tall("triumphal arch", (10.0, 3.0), 14.0, (225, 220, 205), ("triumphal", "arch")),
    _Tall("bronze statue", (4.0, 4.0), 9.0, (110, 120, 90), ("bronze", "statue")),
    _Tall("weather radar", (5.0, 5.0), 18.0, (245, 245, 250), ("weather", "radar")),
    _Tall("stupa", (9.0, 9.0), 14.0, (240, 235, 225), ("stupa",)),
    _Tall("chalet", (10.0, 8.0), 9.0, (225, 210, 170), ("chalet",)),
    _Tall("brewery", (16.0, 12.0), 11.0, (170, 150, 120), ("brewery",), ((5.0, 3.0), (2.5, 2.5), 22.0)),
    _Tall("substation", (12.0, 10.0), 8.0, (160, 170, 175), ("substation",)),
    _Tall("boathouse", (10.0, 8.0), 7.0, (60, 90, 140), ("boathouse",)),
    _Tall("minaret", (3.0, 3.0), 28.0, (240, 240, 230), ("minaret",)),
    _Tall("gatehouse", (10.0, 8.0), 10.0, (200, 195, 175), ("gatehouse",)),
    _Tall("mine headframe", (6.0, 6.0), 25.0, (80, 80, 85), ("mine", "headframe")),
    _Tall("pumphouse", (8.0, 6.0), 7.0, (180, 200, 210), ("pumphouse",)),
    _Tall("abbey", (18.0, 12.0), 14.0, (205, 195, 170), ("abbey",), ((6.0, 0.0), (4.0, 4.0), 26.0)),
    _Tall("satellite dish", (8.0, 8.0), 12.0, (245, 245, 245), ("satellite", "dish")),
    _Tall("rotunda", (10.0, 10.0), 12.0, (230, 220, 200), ("rotunda",)),
    _Tall("bathhouse", (12.0, 8.0), 7.0, (230, 215, 190), ("bathhouse",)),
    _Tall("pyramid", (10.0, 10.0), 12.0, (220, 200, 150), ("pyramid",)),
    _Tall("microwave relay", (3.0, 3.0), 28.0, (200, 200, 205), ("microwave", "relay")),
    _Tall("courthouse", (14.0, 10.0), 12.0, (215, 215, 200), ("courthouse", "court")),
    _Tall("youth hostel", (16.0, 10.0), 11.0, (120, 160, 190), ("youth", "hostel")),
    _Tall("carousel", (10.0, 10.0), 8.0, (240, 190, 200), ("carousel",)),
    _Tall("sundial column", (3.0, 3.0), 11.0, (235, 230, 210), ("sundial", "column")),
    _Tall("maypole", (2.0, 2.0), 12.0, (240, 210, 30), ("maypole",)),
    _Tall("teahouse", (9.0, 9.0), 8.0, (110, 150, 100), ("teahouse",)),
    _Tall("standpipe", (5.0, 5.0), 24.0, (70, 120, 190), ("standpipe",)),
    _Tall("gas holder", (14.0, 14.0), 16.0, (140, 150, 140), ("gas", "holder")),
    _Tall("brickworks", (16.0, 10.0), 9.0, (190, 120, 80), ("brickworks",), ((5.0, 2.0), (2.5, 2.5), 20.0)),
)


def _wild_sites(nodes: dict, paths: dict) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Candidate landmark sites: (point, unit direction of the path there) at every junction that is
    not a goal, at every bend of every path, and on every path into a goal ``_GOAL_SITE_BACK_M``
    before its end (the last stretch of a route looks towards the goal, past what stands there)."""
    sites = []
    for name, points in paths.items():
        a, b = [*name.split("-"), ""][:2]
        for i in range(len(points)):
            is_end = i in (0, len(points) - 1)
            node = (a if i == 0 else b) if is_end else ""
            if is_end and node not in _WILD_JUNCTIONS:
                continue
            j = min(i + 1, len(points) - 1)
            k = max(j - 1, 0)
            direction = points[j] - points[k]
            sites.append(
                (np.asarray(points[i], dtype=float), direction / max(float(np.hypot(*direction)), 1e-9))
            )
        for end, line in ((a, points[::-1]), (b, points)):
            if end in nodes and end not in _WILD_JUNCTIONS:
                sites.append(_back_along(np.asarray(line, dtype=float), _GOAL_SITE_BACK_M))
    return sites


_WILD_JUNCTIONS = ("wn", "wm", "ws", "en", "em", "es", "trailhead")
_GOAL_SITE_BACK_M = 40.0


def _back_along(line: NDArray[np.float64], back_m: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(point, unit direction of travel) ``back_m`` before the end of the polyline ``line`` (N, 2)."""
    remaining = back_m
    for k in range(len(line) - 1, 0, -1):
        segment = line[k] - line[k - 1]
        length = float(np.hypot(*segment))
        if length >= remaining and length > 0.0:
            return line[k] - segment * (remaining / length), segment / length
        remaining -= length
    segment = line[1] - line[0]
    return line[0].copy(), segment / max(float(np.hypot(*segment)), 1e-9)


def _tall_landmarks(
    c: _Canvas,
    rng: np.random.Generator,
    sites: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
    pool: Sequence[_Tall],
    min_spacing_m: float = 120.0,
    place: Callable[..., bool] | None = None,
) -> None:
    """Place each landmark of ``pool`` beside the network at a site, spreading them out (each next
    one at the free site farthest from those placed, never closer than ``min_spacing_m``), 7-10 m to
    the side of the path in a clearing; a site where it does not fit is skipped."""
    points = np.array([p for p, _ in sites]).reshape(-1, 2)
    order = rng.permutation(len(sites))
    placed: list[NDArray[np.float64]] = []
    used = np.zeros(len(sites), dtype=bool)
    for tall in pool:
        while True:
            if placed:
                gap = np.min(np.linalg.norm(points[:, None] - np.array(placed)[None], axis=2), axis=1)
            else:
                gap = np.full(len(sites), np.inf)
            gap[used] = -1.0
            best = int(order[np.argmax(gap[order])])
            if gap[best] < min_spacing_m:
                return
            used[best] = True
            if (place or _place_tall)(c, rng, sites[best], tall):
                placed.append(points[best])
                break


def _place_tall(
    c: _Canvas, rng: np.random.Generator, site: tuple[NDArray[np.float64], NDArray[np.float64]], tall: _Tall
) -> bool:
    point, direction = site
    normal = np.array([-direction[1], direction[0]])
    reach = max(tall.size) / 2 * math.sqrt(2.0) + _PATH_WIDTH_M / 2 + 3.0
    for side in (1.0, -1.0) if rng.random() < 0.5 else (-1.0, 1.0):
        centre = point + side * normal * reach
        where = c.box_rect(centre, np.asarray(tall.size) + 4.0)
        if not c.free(where, (Terrain.GRASS, Terrain.TREE, Terrain.BUSH, Terrain.ROUGH)):
            continue
        c.clear(centre, max(tall.size) / 2 * math.sqrt(2.0) + 3.0)
        index = c.solid(tall.name, "landmark", centre, tall.size, tall.height_m, tall.colour, tall.words)
        if tall.extra is not None:
            (dx, dy), size, height = tall.extra
            c.solid_part(index, centre + np.array([dx, dy]), size, height)
        return True
    return False


# -- Suburban --------------------------------------------------------------------------------------

_SIDEWALK_M = 3.0
_CURB_M = 0.5
_RAMP_M = 4.0


@dataclass(frozen=True)
class _Road:
    vertical: bool
    """True for a north-south road (constant x)."""
    centre_m: float
    half_width_m: float

    @property
    def outer_m(self) -> float:
        """Distance from the centre line to the outer edge of the sidewalk."""
        return self.half_width_m + _CURB_M + _SIDEWALK_M


@dataclass(frozen=True)
class _Block:
    """The land between sidewalks: [x0, x1) x [y0, y1); ``south`` etc. say where a road borders it."""

    x0: float
    y0: float
    x1: float
    y1: float
    south: bool
    north: bool
    west: bool
    east: bool

    @property
    def centre(self) -> NDArray[np.float64]:
        return np.array([(self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2])

    @property
    def width_m(self) -> float:
        return self.x1 - self.x0

    @property
    def depth_m(self) -> float:
        return self.y1 - self.y0


def _build_suburban(c: _Canvas, rng: np.random.Generator) -> None:
    roads_x, roads_y = _road_grid(c, rng, True), _road_grid(c, rng, False)
    roads = roads_x + roads_y
    _paint_roads(c, rng, roads)
    blocks = _blocks(c, roads_x, roads_y)
    main = min(roads_y, key=lambda r: abs(r.centre_m - c.size_m / 2))
    avenue = min(roads_x, key=lambda r: abs(r.centre_m - c.size_m / 2))
    special = _assign_special_blocks(c, blocks)
    houses: list[_House] = []
    for block in blocks:
        kind = special.get(block)
        if kind is None:
            houses += _fill_residential(c, rng, block)
        else:
            _SPECIAL_FILLERS[kind](c, rng, block)
    _school(c, rng, blocks, special, main)
    _street_distractors(c, rng, blocks, special, main, houses)
    _tall_landmarks(
        c, rng, _suburban_sites(c, roads_x, roads_y), _SUBURBAN_TALL, min_spacing_m=150.0, place=_place_corner
    )
    x_mid, y_mid = c.size_m / 2, c.size_m / 2
    c.register(
        "main road",
        "area",
        (x_mid, main.centre_m),
        TERRAIN[Terrain.PAVED].colour,
        ("main", "road", "street"),
    )
    c.register(
        "oak avenue",
        "area",
        (avenue.centre_m, y_mid),
        TERRAIN[Terrain.PAVED].colour,
        ("oak", "avenue", "road"),
    )


def _road_grid(c: _Canvas, rng: np.random.Generator, vertical: bool) -> list[_Road]:
    """Straight roads every 160-210 m; the one nearest the middle is the 9-10 m main road / avenue."""
    centres = []
    position = float(rng.uniform(50.0, 75.0))
    while position < c.size_m - 45.0:
        centres.append(position)
        position += float(rng.uniform(160.0, 210.0))
    widest = int(np.argmin(np.abs(np.asarray(centres) - c.size_m / 2)))
    halves = rng.uniform(3.0, 4.0, len(centres))
    halves[widest] = 4.5 if vertical else 5.0
    return [_Road(vertical, x, float(h)) for x, h in zip(centres, halves, strict=True)]


def _paint_roads(c: _Canvas, rng: np.random.Generator, roads: list[_Road]) -> None:
    """Sidewalks, then curb lines with ramps, then road surfaces (so crossings stay open)."""
    axis = (np.arange(c.n) + 0.5) * c.cell_m
    for road in roads:
        for lo, hi in ((-road.outer_m, road.outer_m),):
            c.paint(_band(c, road, lo, hi), Terrain.PAVED)
    for road in roads:
        curb_on = _curb_pattern(rng, axis, road, roads)
        for side in (-1, 1):
            lo, hi = sorted((side * road.half_width_m, side * (road.half_width_m + _CURB_M)))
            rows, cols = _band(c, road, lo, hi)
            if road.vertical:
                c.paint(
                    (np.arange(c.n)[curb_on][:, None], np.arange(cols.start, cols.stop)[None, :]),
                    Terrain.CURB,
                )
            else:
                c.paint(
                    (np.arange(rows.start, rows.stop)[:, None], np.arange(c.n)[curb_on][None, :]),
                    Terrain.CURB,
                )
    for road in roads:
        c.paint(_band(c, road, -road.half_width_m, road.half_width_m), Terrain.PAVED)


def _band(c: _Canvas, road: _Road, lo: float, hi: float) -> tuple[slice, slice]:
    """Cells from ``lo`` to ``hi`` metres across a road's centre line, along its whole length."""
    if road.vertical:
        return c.rect(road.centre_m + lo, 0.0, road.centre_m + hi, c.size_m)
    return c.rect(0.0, road.centre_m + lo, c.size_m, road.centre_m + hi)


def _curb_pattern(
    rng: np.random.Generator, axis: NDArray[np.float64], road: _Road, roads: list[_Road]
) -> NDArray[np.bool_]:
    """Cells along a road that carry a curb: none at crossings or corners, a ramp every 35-50 m."""
    on = np.ones(len(axis), dtype=bool)
    for other in roads:
        if other.vertical != road.vertical:
            on &= np.abs(axis - other.centre_m) > other.half_width_m + _CURB_M
            on[np.abs(np.abs(axis - other.centre_m) - other.outer_m + _SIDEWALK_M / 2) < _SIDEWALK_M / 2] = (
                False
            )
    ramp = float(rng.uniform(10.0, 40.0))
    while ramp < axis[-1]:
        on[np.abs(axis - ramp) < _RAMP_M / 2] = False
        ramp += float(rng.uniform(35.0, 50.0))
    return on


def _blocks(c: _Canvas, roads_x: list[_Road], roads_y: list[_Road]) -> list[_Block]:
    """The rectangles between the sidewalks (and the scene's edges)."""

    def spans(roads: list[_Road]) -> list[tuple[float, float, bool, bool]]:
        edges = [(0.0, False)] + [(r.centre_m, True) for r in roads] + [(c.size_m, False)]
        out = []
        for (a, road_a), (b, road_b) in itertools.pairwise(edges):
            lo = a + (_outer(roads, a) if road_a else 0.0)
            hi = b - (_outer(roads, b) if road_b else 0.0)
            if hi - lo >= 20.0:
                out.append((lo, hi, road_a, road_b))
        return out

    return [
        _Block(x0, y0, x1, y1, south=s, north=n, west=w, east=e)
        for y0, y1, s, n in spans(roads_y)
        for x0, x1, w, e in spans(roads_x)
    ]


def _outer(roads: list[_Road], centre: float) -> float:
    return next(r.outer_m for r in roads if r.centre_m == centre)


_SPECIAL_TARGETS = {
    "library": (0.2, 0.8),
    "post office": (0.8, 0.2),
    "park": (0.5, 0.8),
    "campus": (0.25, 0.3),
    "museum": (0.45, 0.55),
    "construction": (0.7, 0.45),
}


def _assign_special_blocks(c: _Canvas, blocks: list[_Block]) -> dict[_Block, str]:
    """Each special use gets the free block nearest its target, interior (road on both sides) first."""
    free = [b for b in blocks if b.south and b.north and b.width_m >= 100.0 and b.depth_m >= 100.0]
    free += [b for b in blocks if b not in free and b.width_m >= 70.0 and b.depth_m >= 70.0]
    special: dict[_Block, str] = {}
    for kind, target in _SPECIAL_TARGETS.items():
        pool = [b for b in free if b not in special] or [b for b in blocks if b not in special]
        interior = [b for b in pool if b.south and b.north and b.width_m >= 100.0 and b.depth_m >= 100.0]
        best = min(interior or pool, key=lambda b: float(np.hypot(*(b.centre - np.array(target) * c.size_m))))
        special[best] = kind
    return special


def _street_trees(c: _Canvas, rng: np.random.Generator, b: _Block, inset_m: float = 2.8) -> None:
    """Trees along the block's edges, on lawn cells only."""
    points = []
    for x0, y0, x1, y1 in (
        (b.x0 + inset_m, b.y0 + inset_m, b.x1 - inset_m, b.y0 + inset_m),
        (b.x0 + inset_m, b.y1 - inset_m, b.x1 - inset_m, b.y1 - inset_m),
        (b.x0 + inset_m, b.y0 + inset_m, b.x0 + inset_m, b.y1 - inset_m),
        (b.x1 - inset_m, b.y0 + inset_m, b.x1 - inset_m, b.y1 - inset_m),
    ):
        length = math.hypot(x1 - x0, y1 - y0)
        t = np.arange(rng.uniform(3.0, 10.0), length, rng.uniform(12.0, 16.0)) / max(length, 1e-9)
        points.append(np.stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0)], axis=-1))
    trees = np.concatenate(points)
    heights = rng.uniform(6.0, 12.0, len(trees)).astype(np.float32)
    c.paint_columns(trees, rng.uniform(1.5, 2.0, len(trees)), heights, Terrain.TREE, only=Terrain.GRASS)


def _hedge(c: _Canvas, rng: np.random.Generator, x0: float, y0: float, x1: float, y1: float) -> None:
    """A 1 m hedge along an axis-aligned segment with a 1.5-2.5 m gap every 25-45 m."""
    c.paint(c.rect(min(x0, x1) - 0.5, min(y0, y1) - 0.5, max(x0, x1) + 0.5, max(y0, y1) + 0.5), Terrain.BUSH)
    horizontal = abs(x1 - x0) >= abs(y1 - y0)
    lo, hi = (min(x0, x1), max(x0, x1)) if horizontal else (min(y0, y1), max(y0, y1))
    gap = lo + float(rng.uniform(5.0, 20.0))
    while gap < hi - 3.0:
        width = float(rng.uniform(1.5, 2.5))
        if horizontal:
            c.paint(c.rect(gap, y0 - 0.6, gap + width, y0 + 0.6), Terrain.GRASS)
        else:
            c.paint(c.rect(x0 - 0.6, gap, x0 + 0.6, gap + width), Terrain.GRASS)
        gap += width + float(rng.uniform(25.0, 45.0))


@dataclass(frozen=True)
class _House:
    index: int
    """Index of the building object."""
    front_xy: tuple[float, float]
    """Centre of the façade facing the street, where its walkway ends."""
    side: str
    """The block side it faces: "south", "north", "west" or "east"."""


_OUTWARD = {"south": (0.0, -1.0), "north": (0.0, 1.0), "west": (-1.0, 0.0), "east": (1.0, 0.0)}


def _building_row(
    c: _Canvas,
    rng: np.random.Generator,
    b: _Block,
    side: str,
    span: tuple[float, float],
    depth_max_m: float,
    heights: tuple[float, float],
) -> list[_House]:
    """Buildings along one side of a block over ``span`` (x for south/north rows, y for west/east),
    6-9 m behind the sidewalk with a 2 m walkway each, 1.5-2.5 m passages or 6-15 m gaps between."""
    horizontal = side in ("south", "north")
    edge = {"south": b.y0, "north": b.y1, "west": b.x0, "east": b.x1}[side]
    inward = 1.0 if side in ("south", "west") else -1.0
    front = edge + inward * float(rng.uniform(6.0, 9.0))
    u = span[0] + float(rng.uniform(0.0, 6.0))
    out = []
    while span[1] - u >= 10.0:
        width = min(float(rng.uniform(10.0, 30.0)), span[1] - u)
        back = front + inward * float(rng.uniform(10.0, max(depth_max_m, 10.5)))
        (v0, v1), (w0, w1) = sorted((front, back)), sorted((edge, front))
        mid = u + width / 2
        rect, walk = (
            ((u, v0, u + width, v1), (mid - 1.0, w0, mid + 1.0, w1))
            if horizontal
            else ((v0, u, v1, u + width), (w0, mid - 1.0, w1, mid + 1.0))
        )
        height = float(rng.uniform(*heights))
        centre = ((rect[0] + rect[2]) / 2, (rect[1] + rect[3]) / 2)
        colour = _FACADES[int(rng.integers(len(_FACADES)))]
        index = c.register(f"building {len(c.objects)}", "building", centre, colour, ("building",), height)
        c.paint(c.rect(*rect), Terrain.BUILDING, height, index)
        c.paint(c.rect(*walk), Terrain.PAVED)
        out.append(_House(index, (mid, front) if horizontal else (front, mid), side))
        gap = float(rng.uniform(1.5, 2.5)) if rng.random() < 0.45 else float(rng.uniform(6.0, 15.0))
        u += width + gap
    return out


def _backyard_sheds(c: _Canvas, rng: np.random.Generator, b: _Block, band: tuple[float, float]) -> None:
    """A few garages and sheds (4-8 m, 3-4 m tall) in the backyards, where the lawn is free."""
    for _ in range(int(rng.integers(2, 7))):
        size = rng.uniform(4.0, 8.0, 2)
        centre = (float(rng.uniform(b.x0 + 15.0, b.x1 - 15.0)), float(rng.uniform(*band)))
        if c.free(c.box_rect(centre, size + 4.0)):
            height = float(rng.uniform(3.0, 4.0))
            c.solid(f"building {len(c.objects)}", "building", centre, size, height, _FACADES[0], ("garage",))


def _fill_residential(c: _Canvas, rng: np.random.Generator, b: _Block) -> list[_House]:
    """Lawns, street trees, hedges with narrow gaps, and rows of buildings around the block."""
    if b.width_m < 30.0 or b.depth_m < 30.0:
        _street_trees(c, rng, b)
        return []
    heights = (10.0, 25.0) if rng.random() < 0.3 else (6.0, 15.0)
    two_rows = b.depth_m >= 70.0
    if two_rows:
        _hedge(c, rng, b.x0 + 3.0, b.centre[1], b.x1 - 3.0, b.centre[1])
    if rng.random() < 0.5:
        for y in ((b.y0 + 4.8,) if b.south else ()) + ((b.y1 - 4.8,) if b.north else ()):
            _hedge(c, rng, b.x0 + 1.0, y, b.x1 - 1.0, y)
    _street_trees(c, rng, b)
    depth_max = min(30.0, b.depth_m / 2 - 14.0) if two_rows else min(25.0, b.depth_m - 20.0)
    out = []
    if b.south or not b.north:
        out += _building_row(c, rng, b, "south", (b.x0 + 3.0, b.x1 - 3.0), depth_max, heights)
    if b.north and (two_rows or not b.south):
        out += _building_row(c, rng, b, "north", (b.x0 + 3.0, b.x1 - 3.0), depth_max, heights)
    band = (b.y0 + 9.0 + depth_max + 5.0, b.y1 - 9.0 - depth_max - 5.0) if two_rows else (0.0, 0.0)
    if band[1] - band[0] >= 20.0 and b.width_m >= 80.0:
        side_depth = min(25.0, b.width_m / 2 - 25.0)
        for side, road in (("west", b.west), ("east", b.east)):
            if road:
                out += _building_row(c, rng, b, side, band, side_depth, heights)
        _backyard_sheds(c, rng, b, band)
    return out


def _front_building(
    c: _Canvas,
    b: _Block,
    name: str,
    size: tuple[float, float],
    height_m: float,
    setback_m: float,
    colour: RGB,
) -> tuple[int, float]:
    """A landmark building centred on the block's south side behind a paved plaza; (its index, front y)."""
    front = b.y0 + setback_m
    centre = np.array([b.centre[0], front + size[1] / 2])
    c.paint(c.rect(centre[0] - 9.0, b.y0, centre[0] + 9.0, front), Terrain.PAVED)
    index = c.solid(name, "landmark", centre, size, height_m, colour, tuple(name.split()))
    return index, front


def _porch(c: _Canvas, name: str, kind: str, x: float, front_y: float, prop: _Prop, host: int) -> int:
    """A small solid entrance box in front of a south façade (its back touches the façade), part of
    the building ``host``."""
    centre = (x, front_y - prop.size[1] / 2)
    return c.solid(name, kind, centre, prop.size, prop.height_m, prop.colour, prop.words, part_of=host)


def _fill_library(c: _Canvas, rng: np.random.Generator, b: _Block) -> None:
    _street_trees(c, rng, b)
    host, front = _front_building(c, b, "library", (40.0, 24.0), 14.0, 14.0, (176, 120, 96))
    # its 48 m clock tower (a civic landmark, as on many town libraries) on the façade's west end
    c.solid_part(host, (b.centre[0] - 16.0, front + 4.0), (8.0, 8.0), 48.0)
    entrance = _Prop("red library entrance", (3.0, 1.0), 3.2, RED, ("red", "library", "entrance"))
    _porch(c, entrance.name, "poi", b.centre[0], front, entrance, host)
    c.solid(
        "red mailbox",
        "distractor",
        (b.centre[0] + 12.0, b.y0 + 1.5),
        (0.6, 0.6),
        1.2,
        RED,
        ("red", "mailbox"),
    )
    _building_row(c, rng, b, "north", (b.x0 + 3.0, b.x1 - 3.0), min(20.0, b.depth_m / 2 - 25.0), (8.0, 16.0))


def _fill_museum(c: _Canvas, rng: np.random.Generator, b: _Block) -> None:
    _street_trees(c, rng, b)
    host, front = _front_building(c, b, "museum", (45.0, 28.0), 16.0, 14.0, (214, 206, 190))
    entrance = _Prop("red museum entrance", (3.0, 1.0), 3.2, RED, ("red", "museum", "entrance"))
    _porch(c, entrance.name, "distractor", b.centre[0], front, entrance, host)
    _building_row(c, rng, b, "north", (b.x0 + 3.0, b.x1 - 3.0), min(20.0, b.depth_m / 2 - 28.0), (8.0, 16.0))


def _fill_post_office(c: _Canvas, rng: np.random.Generator, b: _Block) -> None:
    """The post office on the south side, its parking lot (school bus, dumpster) to the east."""
    _street_trees(c, rng, b)
    host, front = _front_building(c, b, "post office", (26.0, 16.0), 8.0, 12.0, (196, 186, 168))
    door = _Prop("blue post office door", (1.6, 0.5), 2.4, BLUE, ("blue", "post", "office", "door"))
    _porch(c, door.name, "poi", b.centre[0], front, door, host)
    c.solid(
        "blue mailbox",
        "distractor",
        (b.centre[0] - 11.0, b.y0 + 1.5),
        (0.6, 0.6),
        1.2,
        BLUE,
        ("blue", "mailbox", "post"),
    )
    lot = (b.centre[0] + 22.0, b.y0, min(b.x1 - 6.0, b.centre[0] + 72.0), b.y0 + 40.0)
    c.paint(c.rect(*lot), Terrain.PAVED)
    c.register(
        "parking lot",
        "area",
        ((lot[0] + lot[2]) / 2, (lot[1] + lot[3]) / 2),
        TERRAIN[Terrain.PAVED].colour,
        ("parking", "lot"),
    )
    c.solid(
        "blue dumpster",
        "distractor",
        (lot[2] - 2.0, lot[3] - 1.5),
        (2.0, 1.2),
        1.4,
        BLUE,
        ("blue", "dumpster"),
    )
    c.solid(
        "yellow school bus",
        "distractor",
        (lot[0] + 4.0, (lot[1] + lot[3]) / 2),
        (2.6, 11.0),
        3.0,
        YELLOW,
        ("yellow", "school", "bus"),
    )
    _building_row(c, rng, b, "north", (b.x0 + 3.0, b.x1 - 3.0), min(20.0, b.depth_m / 2 - 25.0), (6.0, 14.0))


def _fill_campus(c: _Canvas, rng: np.random.Generator, b: _Block) -> None:
    """The teaching building on the north side facing "the lawn", crossed by two diagonal footpaths."""
    width = min(80.0, 0.6 * b.width_m)
    centre = np.array([b.centre[0], b.y1 - 10.0 - 12.0])
    c.solid(
        "teaching building",
        "landmark",
        centre,
        (width, 24.0),
        20.0,
        (190, 170, 150),
        ("teaching", "building"),
    )
    lawn = (b.x0 + 8.0, b.y0 + 8.0, b.x1 - 8.0, centre[1] - 12.0 - 6.0)
    ring = np.array(
        [[lawn[0], lawn[1]], [lawn[2], lawn[1]], [lawn[2], lawn[3]], [lawn[0], lawn[3]], [lawn[0], lawn[1]]]
    )
    _path_trees(c, rng, _densify(ring, 11.0))
    _street_trees(c, rng, b)
    for start, end in (((lawn[0], lawn[1]), (lawn[2], lawn[3])), ((lawn[2], lawn[1]), (lawn[0], lawn[3]))):
        c.paint_path(
            np.array([(start[0] - 8.0, start[1] - 8.0), start, end, (end[0] + 8.0, end[1] + 8.0)]),
            3.0,
            Terrain.PAVED,
        )
    c.paint(c.rect(b.centre[0] - 1.5, b.y0, b.centre[0] + 1.5, centre[1] - 12.0), Terrain.PAVED)
    where = c.rect(*lawn)
    c.area_landmark("the lawn", where, c.terrain[where] == Terrain.GRASS, ("lawn", "grass"))


def _path_trees(c: _Canvas, rng: np.random.Generator, points: NDArray) -> None:
    heights = rng.uniform(7.0, 14.0, len(points)).astype(np.float32)
    c.paint_columns(points, rng.uniform(1.8, 2.6, len(points)), heights, Terrain.TREE, only=Terrain.GRASS)


def _fill_park(c: _Canvas, rng: np.random.Generator, b: _Block) -> None:
    """Groves, a dirt loop with four entrances, a pond crossed by "park footbridge"."""
    cx, cy = b.centre
    pond_r = np.array([min(40.0, 0.2 * b.width_m), min(25.0, 0.15 * b.depth_m)])
    pond_where, pond = _wild_lake(c, rng, b.centre + np.array([0.0, 0.1 * b.depth_m]), pond_r)
    trees = _jittered_grid(rng, c.size_m, 7.0)
    inside = (
        (trees[:, 0] > b.x0 + 4)
        & (trees[:, 0] < b.x1 - 4)
        & (trees[:, 1] > b.y0 + 4)
        & (trees[:, 1] < b.y1 - 4)
    )
    trees = trees[inside]
    grove = np.sin(trees[:, 0] / 23.0 + rng.uniform(0, 6)) * np.cos(trees[:, 1] / 19.0 + rng.uniform(0, 6))
    trees = trees[rng.random(len(trees)) < np.clip(grove, 0.05, 0.8)]
    _path_trees(c, rng, trees)
    bushes = trees[rng.random(len(trees)) < 0.2] + rng.uniform(-3.0, 3.0, (1, 2))
    c.paint_flat(c.disk_cells(bushes, 1.0)[0], Terrain.BUSH, keep=[t for t in Terrain if t != Terrain.GRASS])
    around = c.terrain[pond_where]
    cleared = np.isin(around, (Terrain.TREE, Terrain.BUSH))
    for array, value in ((c.terrain, Terrain.GRASS), (c.column_m, 0.0)):
        array[pond_where][cleared] = value
    for array, value in ((c.terrain, Terrain.WATER), (c.column_m, 0.0)):
        array[pond_where][pond] = value
    loop = np.array(
        [
            [b.x0 + 10, b.y0 + 10],
            [b.x1 - 10, b.y0 + 10],
            [b.x1 - 10, b.y1 - 10],
            [b.x0 + 10, b.y1 - 10],
            [b.x0 + 10, b.y0 + 10],
        ]
    )
    c.paint_path(loop, 3.0, Terrain.DIRT)
    for end in ((cx, b.y0), (cx, b.y1), (b.x0, cy), (b.x1, cy)):  # entrances from the sidewalks
        inner = (cx + (end[0] - cx) * 0.8, cy + (end[1] - cy) * 0.8)
        c.paint_path(
            np.array([end, inner]), 3.0, Terrain.DIRT, keep=(Terrain.WATER, Terrain.PAVED, Terrain.CURB)
        )
    py = float(b.centre[1] + 0.1 * b.depth_m)
    c.paint_path(np.array([(b.x0 + 10, py), (b.x1 - 10, py)]), 3.0, Terrain.DIRT)
    cols = pond_where[1]
    pond_cols = np.nonzero(pond.any(axis=0))[0]
    x0 = (cols.start + pond_cols[0]) * c.cell_m - 2.0
    x1 = (cols.start + pond_cols[-1] + 1) * c.cell_m + 2.0
    index = c.register(
        "park footbridge", "landmark", ((x0 + x1) / 2, py), WOOD, ("park", "footbridge", "bridge")
    )
    c.paint(c.rect(x0, py - 2.0, x1, py + 2.0), Terrain.BRIDGE, obj=index)
    c.register("the park", "area", b.centre, TERRAIN[Terrain.GRASS].colour, ("park",))
    c.area_landmark("the pond", pond_where, pond, ("pond", "water"))


def _fill_construction(c: _Canvas, rng: np.random.Generator, b: _Block) -> None:
    """Rough, torn-up ground (only the legged robot may cross it) with a yellow excavator."""
    _street_trees(c, rng, b)
    site = (b.x0 + 6.0, b.y0 + 6.0, b.x1 - 6.0, b.y1 - 6.0)
    where = c.rect(*site)
    c.paint(where, Terrain.ROUGH)
    centre = np.array([(site[0] + site[2]) / 2, (site[1] + site[3]) / 2])
    c.register("construction site", "area", centre, TERRAIN[Terrain.ROUGH].colour, ("construction", "site"))
    c.solid(
        "yellow excavator",
        "distractor",
        centre + np.array([15.0, 10.0]),
        (6.0, 3.0),
        3.0,
        YELLOW,
        ("yellow", "excavator"),
    )


_SPECIAL_FILLERS = {
    "library": _fill_library,
    "post office": _fill_post_office,
    "park": _fill_park,
    "campus": _fill_campus,
    "museum": _fill_museum,
    "construction": _fill_construction,
}


def _school(c: _Canvas, rng: np.random.Generator, blocks: list[_Block], special: dict, main: _Road) -> None:
    """The school behind the main road's north sidewalk: a 40 x 18 m, 11 m building behind a 1.8 m
    wall along the sidewalk with the yellow school gate (the goal) in it, a paved yard between; the
    block's lawn is cleared of street trees within 30 m of the gate, so it can be seen along the road."""
    edge = main.centre_m + main.outer_m
    candidates = [b for b in blocks if abs(b.y0 - edge) < 1e-6 and b.width_m >= 70.0 and b.depth_m >= 50.0]
    plain = [b for b in candidates if b not in special] or candidates
    block = min(plain, key=lambda b: abs(b.centre[0] - 0.72 * c.size_m))
    x = float(block.centre[0] + rng.uniform(-0.1, 0.1) * block.width_m)
    yard = c.rect(x - 26.0, edge, x + 26.0, edge + 40.0)
    _clear_lot(c, yard)
    c.paint(yard, Terrain.PAVED)
    school = c.solid("school", "building", (x, edge + 25.0), (40.0, 18.0), 11.0, (205, 190, 160), ("school",))
    wall = c.register(
        "school wall", "building", (x, edge + 1.0), (185, 175, 160), ("wall",), 1.8, part_of=school
    )
    for x0, x1 in ((x - 26.0, x - 2.0), (x + 2.0, x + 26.0)):
        c.paint(c.rect(x0, edge + 0.7, x1, edge + 1.3), Terrain.BUILDING, 1.8, wall)
    c.solid(
        "yellow school gate",
        "poi",
        (x, edge + 1.0),
        (4.0, 0.4),
        2.2,
        YELLOW,
        ("yellow", "school", "gate"),
        part_of=school,
        goal_point=(x, edge - 0.5),
    )


#: Suburban's landmarks at street corners, 28 of them, 6-55 m (most above the 6-25 m houses). No name shares a
#: word with a goal ("red library entrance", "blue post office door", "yellow school gate").
_SUBURBAN_TALL = (
    _Tall("water tower", (7.0, 7.0), 28.0, (150, 160, 175), ("water", "tower")),
    _Tall("clock tower", (5.0, 5.0), 30.0, (190, 180, 160), ("clock", "tower")),
    _Tall(
        "brick church",
        (10.0, 18.0),
        12.0,
        (150, 70, 50),
        ("brick", "church"),
        ((0.0, -7.0), (4.0, 4.0), 32.0),
    ),
    _Tall(
        "gas station", (14.0, 10.0), 6.0, (230, 230, 230), ("gas", "station"), ((5.0, -3.0), (1.5, 1.5), 14.0)
    ),
    _Tall("hotel", (20.0, 20.0), 45.0, (120, 140, 160), ("hotel",)),
    _Tall("radio mast", (2.0, 2.0), 40.0, (210, 210, 215), ("radio", "mast")),
    _Tall(
        "fire station", (16.0, 12.0), 9.0, (170, 70, 55), ("fire", "station"), ((5.0, 3.0), (4.0, 4.0), 18.0)
    ),
    _Tall("cinema", (24.0, 18.0), 14.0, (90, 60, 110), ("cinema",)),
    _Tall("glass skyscraper", (16.0, 16.0), 55.0, (100, 130, 150), ("glass", "skyscraper")),
    _Tall("parking garage", (24.0, 24.0), 15.0, (160, 160, 160), ("parking", "garage")),
    _Tall("billboard", (8.0, 1.0), 10.0, (240, 240, 240), ("billboard",)),
    _Tall("pharmacy", (12.0, 10.0), 7.0, (70, 160, 90), ("pharmacy",), ((-4.0, -3.0), (1.0, 1.0), 10.0)),
    _Tall(
        "mosque", (14.0, 14.0), 12.0, (230, 225, 210), ("mosque", "minaret"), ((5.0, -5.0), (3.0, 3.0), 30.0)
    ),
    _Tall("apartment block", (20.0, 14.0), 36.0, (170, 150, 130), ("apartment", "block")),
    _Tall("city hall", (20.0, 16.0), 16.0, (215, 205, 185), ("city", "hall"), ((0.0, 0.0), (5.0, 5.0), 28.0)),
    _Tall("stadium", (40.0, 30.0), 18.0, (200, 200, 205), ("stadium", "arena")),
    _Tall("hospital", (30.0, 20.0), 24.0, (235, 235, 240), ("hospital", "clinic")),
    _Tall("theatre", (20.0, 16.0), 15.0, (150, 50, 70), ("theatre",)),
    _Tall(
        "courthouse",
        (20.0, 16.0),
        16.0,
        (220, 215, 200),
        ("courthouse", "court"),
        ((0.0, 0.0), (5.0, 5.0), 24.0),
    ),
    _Tall("concert hall", (24.0, 18.0), 16.0, (170, 170, 190), ("concert", "hall")),
    _Tall("telecom antenna", (3.0, 3.0), 45.0, (200, 200, 205), ("telecom", "antenna")),
    _Tall("ferris wheel", (20.0, 3.0), 30.0, (230, 80, 60), ("ferris", "wheel")),
    _Tall("art gallery", (18.0, 14.0), 12.0, (245, 245, 240), ("art", "gallery")),
    _Tall("department store", (30.0, 20.0), 20.0, (180, 120, 90), ("department", "store")),
    _Tall("factory chimney", (4.0, 4.0), 40.0, (140, 75, 55), ("factory", "chimney")),
    _Tall("synagogue", (16.0, 12.0), 14.0, (210, 200, 175), ("synagogue",)),
    _Tall(
        "bowling alley",
        (24.0, 14.0),
        7.0,
        (90, 140, 200),
        ("bowling", "alley"),
        ((8.0, 5.0), (1.0, 1.0), 12.0),
    ),
    _Tall("power pylon", (4.0, 4.0), 32.0, (160, 160, 165), ("power", "pylon")),
)


def _suburban_sites(
    c: _Canvas, roads_x: list[_Road], roads_y: list[_Road]
) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Candidate landmark sites at the street corners: the corner of each block at a junction,
    given as (a point beside the corner, the direction of the road it faces)."""
    sites = []
    for rx in roads_x:
        for ry in roads_y:
            for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
                corner = np.array([rx.centre_m + sx * rx.outer_m, ry.centre_m + sy * ry.outer_m])
                sites.append((corner, np.array([sx, sy], dtype=float)))
    return sites


_KEEP_KINDS = ("poi", "distractor", "landmark")


def _clear_lot(c: _Canvas, where: tuple[slice, slice]) -> None:
    """Turn a rectangle into lawn, removing every building that overlaps it as a whole (its object
    stays in the table, as kind "removed", so that indices do not move)."""
    for i in np.unique(c.object_id[where]):
        if i < 0:
            continue
        cells = c.object_id == i
        c.terrain[cells], c.column_m[cells], c.object_id[cells] = Terrain.GRASS, 0.0, NO_OBJECT
        c.objects[i] = dataclasses.replace(c.objects[i], kind="removed")
    c.paint(where, Terrain.GRASS)


def _place_corner(
    c: _Canvas, rng: np.random.Generator, site: tuple[NDArray[np.float64], NDArray[np.float64]], tall: _Tall
) -> bool:
    """A landmark 2 m inside a block's corner (``site``: the corner and the diagonal into the block),
    on whatever was there unless that is water, a bridge or a named object's cell."""
    corner, inward = site
    centre = corner + inward * (np.asarray(tall.size) / 2 + 2.0)
    where = c.box_rect(centre, np.asarray(tall.size) + 2.0)
    if where[0].stop - where[0].start < 2 or where[1].stop - where[1].start < 2:
        return False
    if where[0].start == 0 or where[1].start == 0 or where[0].stop == c.n or where[1].stop == c.n:
        return False
    if np.isin(c.terrain[where], (Terrain.WATER, Terrain.BRIDGE, Terrain.ROUGH)).any():
        return False
    ids = np.unique(c.object_id[where])
    if any(c.objects[i].kind in _KEEP_KINDS or c.objects[i].part_of >= 0 for i in ids if i >= 0):
        return False
    if any(i >= 0 and any(o.part_of == i for o in c.objects) for i in ids):
        return False  # a goal's host
    _clear_lot(c, where)  # the corner lot's houses and sheds make way for the landmark
    index = c.solid(tall.name, "landmark", centre, tall.size, tall.height_m, tall.colour, tall.words)
    if tall.extra is not None:
        (dx, dy), size, height = tall.extra
        c.solid_part(index, centre + np.array([dx * inward[0], dy * inward[1]]), size, height)
    return True


def _lawn_spot(c: _Canvas, b: _Block, x: float, size: tuple[float, float]) -> NDArray[np.float64] | None:
    """A spot on the lawn right behind the block's south sidewalk near ``x``, or None."""
    for dx in (0.0, 6.0, -6.0, 12.0, -12.0, 20.0, -20.0):
        centre = np.array([x + dx, b.y0 + 0.5 + size[1] / 2])
        if c.free(c.box_rect(centre, (size[0] + 1.0, size[1]))):
            return centre
    return None


def _street_distractors(
    c: _Canvas,
    rng: np.random.Generator,
    blocks: list[_Block],
    special: dict,
    main: _Road,
    houses: list[_House],
) -> None:
    """Bench and hydrant along the main road, a bus stop sign elsewhere, a blue door near the post office."""
    edge = main.centre_m + main.outer_m
    along_main = sorted((b for b in blocks if abs(b.y0 - edge) < 1e-6), key=lambda b: b.centre[0])
    props = (
        (_Prop("yellow bench", (1.8, 0.6), 0.9, YELLOW, ("yellow", "bench")), 0.55),
        (_Prop("red fire hydrant", (0.5, 0.5), 0.8, RED, ("red", "fire", "hydrant")), 0.3),
    )
    for prop, fraction in props:
        block = min(along_main, key=lambda b: abs(b.centre[0] - fraction * c.size_m))
        centre = _lawn_spot(c, block, float(block.x0 + rng.uniform(0.2, 0.4) * block.width_m), prop.size)
        if centre is not None:
            c.solid(prop.name, "distractor", centre, prop.size, prop.height_m, prop.colour, prop.words)
    others = [b for b in blocks if b.south and abs(b.y0 - edge) > 1e-6 and b not in special]
    block = min(others, key=lambda b: float(np.hypot(*(b.centre - (0.35 * c.size_m, 0.65 * c.size_m)))))
    centre = _lawn_spot(c, block, float(block.centre[0]), (0.4, 0.4))
    if centre is not None:
        c.solid("bus stop sign", "distractor", centre, (0.4, 0.4), 2.6, YELLOW, ("bus", "stop", "sign"))
    _blue_house_door(c, houses)


def _blue_house_door(c: _Canvas, houses: list[_House]) -> None:
    """A blue front door on the house nearest the post office (a colour and word distractor)."""
    office = np.asarray(next(o for o in c.objects if o.name == "post office").position_m[:2])
    for house in sorted(houses, key=lambda h: math.dist(h.front_xy, office)):
        outward = np.asarray(_OUTWARD[house.side])
        centre = np.asarray(house.front_xy) + 0.25 * outward
        size = (1.4, 0.5) if house.side in ("south", "north") else (0.5, 1.4)
        if c.free(c.box_rect(centre, size), (Terrain.PAVED, Terrain.GRASS)):
            c.solid("blue house door", "distractor", centre, size, 2.2, BLUE, ("blue", "house", "door"))
            return
