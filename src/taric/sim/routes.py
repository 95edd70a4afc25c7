"""Route planning on the world raster and instruction generation (paper Sec. IV-A, docs/paper.md section 3).

Where a platform may be (``traversable_mask``)
    A fine cell (``World.cell_m``) is free for a platform when its terrain class is enterable
    (``Platform.speed_factor``) and a disk of ``Platform.radius_m`` centred on the cell centre
    overlaps no non-enterable cell *square* (distance from the centre to the nearest point of the
    square, not to its centre); everything outside the grid counts as non-enterable. On 0.5 m cells
    both platforms (radius 0.3 / 0.35 m) lose the cells that share an edge with a non-enterable cell,
    so a 0.5 m or 1.0 m gap is closed to them and a 1.5 m gap keeps its middle cell. Because the
    radius exceeds half a cell, a diagonal move between two free cells can never cut the corner of a
    non-enterable cell (a blocked cell touching that corner would have made one of them non-free).

Shortest paths (``shortest_path``, ``shortest_path_length_m``)
    The free mask is downsampled to ``resolution_m`` (an integer multiple of ``cell_m``)
    conservatively: a coarse cell is enterable only if all its fine cells are free, and its cost per
    metre is the mean of ``1 / speed_factor`` over them (so ``shortest_path`` prefers fast terrain);
    ``shortest_path_length_m`` uses unit costs instead (the metric shortest path, SPL's denominator).
    The search is ``skimage.graph.MCP_Geometric`` (Dijkstra on the 8-connected grid, a move costs
    ``length * (cost_a + cost_b) / 2``, infinite costs are never entered) with all enterable coarse
    cells whose centre lies within ``goal_radius_m`` of the goal (plus the goal's own cell) as ends and
    ``find_all_ends=False``: MCP checks ends when they are popped from its heap, so the first end found
    is the cheapest one. The start snaps to the nearest enterable coarse cell within
    ``start_radius_m`` (erosion and conservative downsampling can exclude the start's own cell).

    8-connected grid paths overestimate Euclidean lengths by up to 8.2 % (at 22.5 deg), which would
    bias SPL; with ``smooth=True`` (default) the grid path is pulled taut: greedy string pulling (a
    vertex is skipped when the straight segment that replaces it crosses only enterable coarse cells,
    by exact cell traversal, and is no costlier than the grid sub-path it replaces), then the bends
    slide along the grid path and step to neighbouring enterable cells while that lowers the cost.
    With unit costs every step keeps the polyline in the free space and only shortens it; with speed
    costs the route only gets faster.

    Limits: the result is an upper bound of the continuous shortest path, not the exact optimum. The
    8-connected metric ties between many staircases (e.g. on either side of a block) and MCP picks
    one; pulled taut, a tied alternative can be shorter. So ``shortest_path_length_m`` is exactly <=
    any grid path's length (``smooth=False``, Dijkstra), but after smoothing it can exceed the
    speed-weighted ``shortest_path`` route's length, by a few per cent at most.

    ``Route.length_m`` is the metric length of the returned polyline in metres (not its cost). The
    polyline runs through coarse cell centres, from the start's (snapped) cell to the end cell.
    Bridges and passages must be ~2.5 m wide to be reliably found at 1 m resolution (1 m lost to
    erosion, up to one coarse cell to alignment); pass ``resolution_m=0.5`` to plan on the fine grid
    itself.

Measured results and the history of these decisions: docs/decisions.md, section src/taric/sim/routes.py.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

try:
    from scipy import ndimage
    from skimage.graph import MCP_Geometric
    from skimage.measure import block_reduce
except ImportError as error:  # pragma: no cover - exercised only without the dependency
    raise ImportError(
        "taric.sim.routes needs scikit-image (and scipy): pip install 'scikit-image>=0.22'"
    ) from error

from taric.sim.world import PLATFORMS, Platform, World

__all__ = [
    "Route",
    "shortest_path",
    "shortest_path_length_m",
    "traversable_mask",
]

_EPS = 1e-9


@dataclass(frozen=True, eq=False)
class Route:
    """A planned path: a polyline in the world frame."""

    points_xy: NDArray[np.float64]
    """(K, 2) world (x, y) in metres, K >= 1: coarse cell centres from the start's cell to the end cell."""
    length_m: float
    """Metric length of the polyline in metres (the sum of its segment lengths, not its cost)."""
    platform: str

    def __post_init__(self) -> None:
        points = np.array(self.points_xy, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2 or len(points) == 0:
            raise ValueError(f"points_xy must have shape (K >= 1, 2), actual shape: {points.shape}")
        points.setflags(write=False)
        object.__setattr__(self, "points_xy", points)


# -- validation ------------------------------------------------------------------------------------


def _platform(platform: str) -> Platform:
    if platform not in PLATFORMS:
        raise ValueError(f"unknown platform {platform!r}; valid platforms: {sorted(PLATFORMS)}")
    return PLATFORMS[platform]


def _point(world: World, xy: ArrayLike, name: str) -> NDArray[np.float64]:
    point = np.asarray(xy, dtype=np.float64).reshape(-1)
    if point.shape != (2,):
        raise ValueError(f"{name} must be an (x, y) pair, actual value: {xy!r}")
    if not np.all(np.isfinite(point)):
        raise ValueError(f"{name} must be finite, actual value: {point.tolist()}")
    if not world.inside(point):
        raise ValueError(
            f"{name} {point.tolist()} is outside the world (origin {world.origin_m}, size {world.size_m} m)"
        )
    return point


def _non_negative(value: float, name: str) -> float:
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be finite and >= 0, actual value: {value}")
    return float(value)


def _factor(world: World, resolution_m: float) -> int:
    factor = round(resolution_m / world.cell_m) if math.isfinite(resolution_m) else 0
    if factor < 1 or abs(factor * world.cell_m - resolution_m) > 1e-6 * world.cell_m:
        raise ValueError(
            f"resolution_m must be a positive integer multiple of the world's cell_m {world.cell_m}, "
            f"actual value: {resolution_m}"
        )
    return factor


# -- grids -----------------------------------------------------------------------------------------


def _footprint(radius_m: float, cell_m: float) -> NDArray[np.bool_]:
    """Cell offsets whose square is closer than ``radius_m`` to the centre cell's centre."""
    n = math.ceil(radius_m / cell_m + 0.5)
    offsets = np.abs(np.arange(-n, n + 1, dtype=np.float64))
    gap = np.maximum(offsets - 0.5, 0.0) * cell_m
    return np.hypot(gap[:, None], gap[None, :]) < radius_m


def traversable_mask(world: World, platform: str) -> NDArray[np.bool_]:
    """Fine cells the platform's centre may occupy: enterable terrain, eroded by the platform radius.

    A cell is excluded when a disk of ``radius_m`` around its centre overlaps a non-enterable cell's
    square or leaves the grid (see the module docstring). Returns a (rows, cols) bool array.
    """
    spec = _platform(platform)
    enterable = spec.can_enter()[world.terrain]
    footprint = _footprint(spec.radius_m, world.cell_m)
    pad = footprint.shape[0] // 2
    if pad == 0:
        return enterable
    blocked = np.pad(~enterable, pad, constant_values=True)
    near = ndimage.binary_dilation(blocked, structure=footprint)[pad:-pad, pad:-pad]
    return enterable & ~near


@dataclass(frozen=True)
class _Grid:
    """Coarse cost per metre (inf where not enterable), cell (r, c) centred at origin + (c, r) + 0.5."""

    cost: NDArray[np.float64]
    resolution_m: float
    origin_m: tuple[float, float]

    def cell_of(self, xy: NDArray[np.float64]) -> tuple[int, int]:
        return (
            math.floor((xy[1] - self.origin_m[1]) / self.resolution_m),
            math.floor((xy[0] - self.origin_m[0]) / self.resolution_m),
        )

    def centres(self, cells: NDArray[np.int64]) -> NDArray[np.float64]:
        """World (x, y) of (K, 2) (row, col) cells."""
        rows_cols = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
        return np.stack(
            [
                self.origin_m[0] + (rows_cols[:, 1] + 0.5) * self.resolution_m,
                self.origin_m[1] + (rows_cols[:, 0] + 0.5) * self.resolution_m,
            ],
            axis=-1,
        )

    def cells_near(self, xy: NDArray[np.float64], radius_m: float) -> NDArray[np.int64]:
        """(M, 2) enterable cells whose centre is within ``radius_m`` of ``xy``, nearest first."""
        row, col = self.cell_of(xy)
        n = math.ceil(radius_m / self.resolution_m) + 1
        rows = np.arange(max(row - n, 0), min(row + n + 1, self.cost.shape[0]))
        cols = np.arange(max(col - n, 0), min(col + n + 1, self.cost.shape[1]))
        rr, cc = (a.ravel() for a in np.meshgrid(rows, cols, indexing="ij"))
        cells = np.stack([rr, cc], axis=-1)
        distance = np.linalg.norm(self.centres(cells) - xy, axis=1)
        keep = np.isfinite(self.cost[rr, cc]) & ((distance <= radius_m) | ((rr == row) & (cc == col)))
        order = np.argsort(distance[keep], kind="stable")
        return cells[keep][order]


def _grid(world: World, platform: str, resolution_m: float, *, unit_cost: bool) -> _Grid:
    factor = _factor(world, resolution_m)
    spec = PLATFORMS[platform]
    speed = spec.speed_factors()
    per_metre = np.divide(1.0, speed, out=np.full_like(speed, np.inf), where=speed > 0)
    if unit_cost:
        per_metre = np.where(speed > 0, 1.0, np.inf).astype(np.float32)
    fine = np.where(traversable_mask(world, platform), per_metre[world.terrain], np.float32(np.inf))
    coarse = fine if factor == 1 else block_reduce(fine, (factor, factor), np.mean, cval=np.inf)
    return _Grid(
        cost=np.asarray(coarse, dtype=np.float64), resolution_m=resolution_m, origin_m=world.origin_m
    )


# -- search ----------------------------------------------------------------------------------------


def _segment_cost(cost: NDArray[np.float64], a: tuple[int, int], b: tuple[int, int]) -> float:
    """Cost (cell lengths x cost per metre) of the straight segment between two cell centres.

    Exact traversal: the segment is split where it crosses grid lines (at t = (k - 1/2) / |d| along
    each axis) and each piece is charged the cost of the cell it lies in; pieces that only touch a
    corner have zero length and are dropped. Between 8-neighbours this is MCP_Geometric's move cost.
    """
    rows, cols = abs(b[0] - a[0]), abs(b[1] - a[1])
    if max(rows, cols) <= 1:
        return 0.5 * math.hypot(rows, cols) * (cost[a] + cost[b])
    crossings = ((np.arange(1, rows + 1) - 0.5) / max(rows, 1), (np.arange(1, cols + 1) - 0.5) / max(cols, 1))
    t = np.sort(np.concatenate(([0.0, 1.0], *crossings)))
    pieces = np.diff(t)
    keep = pieces > 1e-12
    middle = (t[:-1] + t[1:])[keep] * 0.5
    r = np.floor(a[0] + 0.5 + middle * (b[0] - a[0])).astype(np.int64)
    c = np.floor(a[1] + 0.5 + middle * (b[1] - a[1])).astype(np.int64)
    return float(math.hypot(rows, cols) * np.dot(cost[r, c], pieces[keep]))


class _Segments:
    """Memoised ``_segment_cost`` on one cost grid."""

    def __init__(self, cost: NDArray[np.float64]) -> None:
        self.cost = cost
        self.memo: dict[tuple[int, int, int, int], float] = {}

    def __call__(self, a: tuple[int, int], b: tuple[int, int]) -> float:
        key = (*a, *b) if a <= b else (*b, *a)
        value = self.memo.get(key)
        if value is None:
            value = self.memo[key] = _segment_cost(self.cost, key[:2], key[2:])
        return value


def _string_pull(
    segments: _Segments, cells: list[tuple[int, int]], cumulative: NDArray[np.float64]
) -> list[int]:
    """Indices of the grid-path vertices kept when each straight shortcut that is enterable and no
    costlier than the grid sub-path it replaces is taken (greedy, from the start)."""
    keep = [0]
    anchor, j = 0, 2
    while j < len(cells):
        shortcut = segments(cells[anchor], cells[j])
        if shortcut <= cumulative[j] - cumulative[anchor] + 1e-9 * (1.0 + cumulative[j]):
            j += 1
            continue
        anchor = j - 1
        keep.append(anchor)
        j = anchor + 2
    keep.append(len(cells) - 1)
    return keep


def _relax(
    segments: _Segments,
    vertices: list[tuple[int, int]],
    candidates: Callable[[tuple[int, int]], list[tuple[int, int]]],
    max_passes: int,
) -> list[tuple[int, int]]:
    """Coordinate descent on the interior vertices of a polyline of cell centres: drop a vertex when
    its neighbours' segment is no costlier, else move it to the cheapest of ``candidates(vertex)``.
    Endpoints stay; the cost only decreases, so the loop ends."""
    vertices = list(vertices)
    for _ in range(max_passes):
        changed, m = False, 1
        while m < len(vertices) - 1:
            before, here, after = vertices[m - 1], vertices[m], vertices[m + 1]
            best = segments(before, here) + segments(here, after)
            if segments(before, after) <= best + 1e-12:
                del vertices[m]
                changed = True
                continue
            for candidate in candidates(here):
                cost = segments(before, candidate) + segments(candidate, after)
                if cost < best - 1e-9:
                    best, vertices[m], changed = cost, candidate, True
            m += 1
        if not changed:
            break
    return vertices


_NEIGHBOURS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))
_SLIDE_CELLS = 10


def _taut(grid: _Grid, path: NDArray[np.int64], cumulative: NDArray[np.float64]) -> NDArray[np.int64]:
    """Pull the grid path taut: greedy shortcuts, then bends slide along the grid path (+-10 cells),
    then bends step to enterable neighbouring cells, each step only lowering the cost.

    On random street grids this leaves unit-cost paths within 0.5 % (mean 0.05 %) of the best
    polyline through the grid path's own vertices (exhaustive search), against 1.9 % for the
    greedy pass alone.
    """
    segments = _Segments(grid.cost)
    cells = [(int(r), int(c)) for r, c in path]
    index_of = {cell: i for i, cell in enumerate(cells)}
    shape = grid.cost.shape

    def along(here: tuple[int, int]) -> list[tuple[int, int]]:
        i = index_of[here]
        return [cells[j] for j in range(max(i - _SLIDE_CELLS, 1), min(i + _SLIDE_CELLS + 1, len(cells) - 1))]

    def beside(here: tuple[int, int]) -> list[tuple[int, int]]:
        near = ((here[0] + dr, here[1] + dc) for dr, dc in _NEIGHBOURS)
        return [q for q in near if 0 <= q[0] < shape[0] and 0 <= q[1] < shape[1] and grid.cost[q] < np.inf]

    vertices = [cells[i] for i in _string_pull(segments, cells, cumulative)]
    vertices = _relax(segments, vertices, along, max_passes=4)
    vertices = _relax(segments, vertices, beside, max_passes=20)
    return np.array(vertices, dtype=np.int64)


def _search(
    grid: _Grid,
    start_xy: NDArray[np.float64],
    goal_xy: NDArray[np.float64],
    goal_radius_m: float,
    start_radius_m: float,
    smooth: bool,
) -> NDArray[np.float64] | None:
    """(K, 2) world points of the cheapest path from the start to the goal disk, or None."""
    starts = grid.cells_near(start_xy, start_radius_m)
    ends = grid.cells_near(goal_xy, goal_radius_m)
    if len(starts) == 0 or len(ends) == 0:
        return None
    mcp = MCP_Geometric(grid.cost, fully_connected=True)
    cumulative, _ = mcp.find_costs([tuple(starts[0])], [tuple(e) for e in ends], find_all_ends=False)
    reached = np.isfinite(cumulative[ends[:, 0], ends[:, 1]])
    if not reached.any():
        return None
    end = ends[np.argmax(reached)]
    cells = np.array(mcp.traceback(tuple(end)), dtype=np.int64).reshape(-1, 2)
    if smooth and len(cells) > 2:
        cells = _taut(grid, cells, cumulative[cells[:, 0], cells[:, 1]])
    return grid.centres(cells)


def _polyline_length_m(points: NDArray[np.float64]) -> float:
    return float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))


def _plan(
    world: World,
    start_xy: ArrayLike,
    goal_xy: ArrayLike,
    platform: str,
    resolution_m: float,
    goal_radius_m: float,
    start_radius_m: float,
    smooth: bool,
    unit_cost: bool,
) -> NDArray[np.float64] | None:
    _platform(platform)
    start = _point(world, start_xy, "start_xy")
    goal = _point(world, goal_xy, "goal_xy")
    goal_radius_m = _non_negative(goal_radius_m, "goal_radius_m")
    start_radius_m = _non_negative(start_radius_m, "start_radius_m")
    grid = _grid(world, platform, resolution_m, unit_cost=unit_cost)
    return _search(grid, start, goal, goal_radius_m, start_radius_m, smooth)


def shortest_path(
    world: World,
    start_xy: ArrayLike,
    goal_xy: ArrayLike,
    platform: str,
    *,
    resolution_m: float = 1.0,
    goal_radius_m: float = 3.0,
    start_radius_m: float = 2.0,
    smooth: bool = True,
) -> Route | None:
    """The fastest route (cost 1 / speed_factor per metre) into the goal disk, None if unreachable.

    The route ends at the cheapest enterable coarse cell whose centre is within ``goal_radius_m`` of
    the goal (the goal itself usually lies on a building). ``length_m`` is the polyline's metric
    length; for the metric shortest length use ``shortest_path_length_m``.
    """
    points = _plan(
        world, start_xy, goal_xy, platform, resolution_m, goal_radius_m, start_radius_m, smooth, False
    )
    if points is None:
        return None
    return Route(points_xy=points, length_m=_polyline_length_m(points), platform=platform)


def shortest_path_length_m(
    world: World,
    start_xy: ArrayLike,
    goal_xy: ArrayLike,
    platform: str,
    *,
    resolution_m: float = 1.0,
    goal_radius_m: float = 3.0,
    start_radius_m: float = 2.0,
    smooth: bool = True,
) -> float | None:
    """Length in metres of the shortest traversable path into the goal disk (SPL's denominator).

    The same search as ``shortest_path`` with unit costs on every enterable cell; None if unreachable.
    """
    points = _plan(
        world, start_xy, goal_xy, platform, resolution_m, goal_radius_m, start_radius_m, smooth, True
    )
    return None if points is None else _polyline_length_m(points)
