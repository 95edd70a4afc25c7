"""Reference policies that bound the task; they use the ground truth, which no method may.

``oracle-route`` (``OracleRoutePolicy``) follows the ground-truth fastest route to the goal under
the same timing as every method: the ceiling of the world as we simulate it.
``taric-oracle-exploration`` (``TaricOracleExplorationPolicy``) is TARIC (the ``taric`` config)
whose exploration bearing is the ground-truth route direction: beside TARIC it tells how much of
TARIC's gap to the ceiling is the exploration cue's and how much the rest of the method's (goal
cue, memory, grounding) or the world's. ``make_policy`` builds either only when it is given the
world and the goal (``world=``, ``goal_index=``), and refuses those for every other method.

Decisions (the issue leaves them open):

* **Route field** (``RouteField``). One cost-to-goal field per (world, goal, platform), computed
  once with ``skimage.graph.MCP_Geometric`` (8-connected Dijkstra) over the cost grid of
  ``taric.sim.routes.shortest_path`` (its private ``_grid``: the platform's eroded free space
  downsampled conservatively to 1 m cells, speed-weighted cost 1 / speed_factor per metre), from
  every end cell at once. Moves cost the same both ways, so the cost from a cell to its cheapest end
  is the cost ``shortest_path`` finds from that cell. Ends are ``shortest_path``'s (the enterable
  coarse cells whose centre lies within ``goal_radius_m`` = 3 m of the goal, the runner's stop
  radius too) narrowed to those that end an episode: cells within ``goal_radius_m -
  arrive_margin_m`` (2.5 m, so that the robot is inside the stop radius when it arrives, not on
  its edge) from which a camera at the robot's camera height sees the goal
  (``sim.visibility.goal_visible``, the runner's success test); if those do not reach the start,
  the cells within 3 m that see the goal; then all of ``shortest_path``'s ends. The tier is chosen
  at the first capture (the start); fields are cached per process (the two references of one
  episode share one).
* **Tracing** (``RouteField.trace``). From a position, the route follows the field downhill: MCP's
  traceback array names for each cell the neighbour it was reached from, i.e. the next cell
  towards the goal, so a trace is a walk of at most ``trace_m`` (40 m) of neighbour steps (~40 in
  Python, microseconds; it runs once per perception update). The position snaps to the nearest
  cell the field reaches within 2 m (``shortest_path``'s start radius), else 5 m. The polyline
  is the position itself, then the cell centres; it ends at an end cell (``reaches_goal``) or
  after ``trace_m``.
* **Which pose.** The simulator attaches the true camera pose of a frame
  (``obs.extras["world_from_cam_gt"]``); the route is traced from it (ground truth, as the
  reference's name says). Guidance and commands are in the odometry frame (the robot tracks
  odometry yaw), so the capture-time offset between the odometry and true poses maps the current
  odometry pose into the world and the heading back (``CapturedRoute``). The benchmark's odometry
  is drift-free, so the offset is the identity there. Without that extra (not a simulator), the
  odometry pose is taken as the truth.
* **Same timing.** ``perceive(obs)`` traces the route at the capture pose and asks the perception
  model nothing (the oracle needs no model call; it does not parse the instruction either); the
  episode runner applies the result with ``update`` after the same latency as every method's, and
  ``guide`` steers along the latest applied route from the current pose, at the guidance rate.
  Robot, controller, stop rule, time budget and takeover are the runner's, as for every method.
* **Steering** (``pursuit_point``). Pure pursuit: the robot's position is projected on the route
  (on its segments that start at most 10 m past the previous projection, so that a route that
  bends back near itself is not short-cut), and the target is the route point ``lookahead_m``
  (5 m) further on, or the farthest point nearer (0.5 m steps, at least 1 m ahead) whose straight
  segment from the robot crosses only enterable coarse cells (``RouteField.clear``): pure pursuit
  alone cuts a right-angled corner by up to 0.35 x the look-ahead, into the building the route
  hugs. The heading
  is the direction to the target; the robot's controller turns in place first when it is more
  than 60 deg off, as for every method, so the guidance never asks for a turn in place. Within
  0.3 m of a route's end at the goal, the guidance stops the robot (``Guidance.stop``: its
  self-stop, at a cell that ends an episode by construction of the end tiers above; under the
  oracle stop rule the runner has ended the episode on arrival already).
* **Guidance form.** ``mode`` "oracle", ``visible`` False (no goal cue), ``bearing_rad`` =
  ``heading_rad`` (the route direction), no memory, no cone, and empty sector arrays (no sector
  evidence: the route is traversable by construction). Without a route (every capture so far
  snapped to no cell of the field) the robot stops, as any method without an executable heading
  does; a capture off the field keeps the route applied before (``off_field_captures``).
  ``stats``: ``steps`` = results applied, ``modes`` ["oracle"], no perception failures.
* **TARIC with oracle exploration.** ``perceive`` makes TARIC's perception calls unchanged, then
  sets ``PerceptionResult.exploration_bearing_rad`` to the route direction at the capture pose:
  the direction ``oracle-route`` would steer at that pose (the pursuit target from the capture
  position on the freshly traced route), in the odometry frame of ``obs.world_from_cam``, as the
  navigator's exploration bearing (a world yaw, not a pixel column). It may lie outside the field
  of view; the navigator then turns to it in place, as to a memory bearing. Goal cue, memory,
  grounding, stale views and detours are TARIC's; the goal pyramid is still laid over the tiles'
  top-K region. A capture off the field keeps TARIC's own bearing.
"""

from __future__ import annotations

import math
from collections import Counter, OrderedDict
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray
from skimage.graph import MCP_Geometric

from taric.config import TaricConfig
from taric.cues import image_box
from taric.geometry import camera_yaw, check_pose, forward_camera_pose, pose_from_xy_yaw, wrap_angle, yaw_of
from taric.navigator import PerceptionResult
from taric.perception.base import Perception
from taric.policies import REFERENCES
from taric.policies.base import Policy, PolicyStats
from taric.policies.taric import TaricPolicy
from taric.sim import routes
from taric.sim.visibility import goal_visible
from taric.sim.world import PLATFORMS, World
from taric.types import Guidance, Observation, Phrases

__all__ = [
    "REFERENCES",
    "CapturedRoute",
    "OracleRoutePolicy",
    "RouteField",
    "RouteOracle",
    "RouteResult",
    "TaricOracleExplorationPolicy",
    "make_reference",
    "pursuit_point",
]

_SNAP_RADII_M = (2.0, 5.0)
_CLEAR_STEP_M = 0.25
_CLEAR_SKIP_M = 0.75
"""``RouteField.clear`` does not test the first 0.75 m from the robot: its own coarse cell may be
one that conservative downsampling excluded (a robot brushing an edge)."""
_STOP_AT_END_M = 0.3
_PROJECTION_WINDOW_M = 10.0
_GRID_CACHE_SIZE = 2
"""Coarse grids kept per process: one per (scene, platform); a benchmark runs two scenes."""
_FIELD_CACHE_SIZE = 12
"""Route fields kept per process (about 16 MB each: 1.6 M cells of 1 m). A generated scene has 3
goals, so the protocol's 2 scenes need 6 fields; a cache of 2 missed at almost every reference
unit (the units run episode by episode, cycling through the goals) and rebuilt a field each time
(~1.2 s of MCP). 12 leaves room for a second end tier per goal."""


# -- the ground-truth route field -----------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RouteField:
    """Cost to the goal of every coarse cell, and for each the next cell downhill (module docstring)."""

    grid: routes._Grid
    """``routes._grid``'s coarse cost per metre (inf where not enterable) and its geometry."""
    cost_to_goal: NDArray[np.float64]
    """Cumulative cost from each cell to its cheapest end (inf where unreachable)."""
    traceback: NDArray[np.int16]
    """MCP's traceback: index into ``offsets`` of (cell - next cell); -1 at an end, -2 unreachable."""
    offsets: tuple[tuple[int, int], ...]
    ends: NDArray[np.int64]
    """(M, 2) end cells (row, col)."""

    @classmethod
    def build(cls, grid: routes._Grid, ends: NDArray[np.int64]) -> RouteField:
        """The field of ``grid`` towards the end cells ``ends`` ((M, 2) row, col; M >= 1)."""
        ends = np.asarray(ends, dtype=np.int64).reshape(-1, 2)
        if len(ends) == 0:
            raise ValueError("a route field needs at least one end cell")
        mcp = MCP_Geometric(grid.cost, fully_connected=True)
        cost, traceback = mcp.find_costs([tuple(int(v) for v in e) for e in ends])
        offsets = tuple((int(r), int(c)) for r, c in np.asarray(mcp.offsets))
        return cls(grid, cost, traceback, offsets, ends)

    @property
    def resolution_m(self) -> float:
        return self.grid.resolution_m

    def centre(self, row: int, col: int) -> tuple[float, float]:
        """World (x, y) of a cell's centre."""
        res, (x0, y0) = self.grid.resolution_m, self.grid.origin_m
        return (x0 + (col + 0.5) * res, y0 + (row + 0.5) * res)

    def reaches(self, row: int, col: int) -> bool:
        rows, cols = self.cost_to_goal.shape
        return 0 <= row < rows and 0 <= col < cols and math.isfinite(self.cost_to_goal[row, col])

    def snap(self, xy: ArrayLike) -> tuple[int, int] | None:
        """The cell nearest to ``xy`` that the field reaches, within 2 m, else 5 m; None if none."""
        point = np.asarray(xy, dtype=np.float64).reshape(2)
        for radius in _SNAP_RADII_M:
            cells = self.grid.cells_near(point, radius)  # enterable cells, nearest first
            for row, col in cells:
                if math.isfinite(self.cost_to_goal[row, col]):
                    return int(row), int(col)
        return None

    def cells_from(self, row: int, col: int, max_length_m: float) -> tuple[list[tuple[int, int]], bool]:
        """The cells downhill from (row, col), itself first, for at most ``max_length_m`` of steps;
        and whether the walk ended at an end cell."""
        if not self.reaches(row, col):
            raise ValueError(f"cell {(row, col)} is not reached by the route field")
        traceback, offsets, res = self.traceback, self.offsets, self.grid.resolution_m
        cells, length = [(row, col)], 0.0
        while True:
            k = int(traceback[row, col])
            if k < 0:  # -1: an end cell (reachable cells never hold -2)
                return cells, True
            if length >= max_length_m:
                return cells, False
            dr, dc = offsets[k]
            row, col = row - dr, col - dc
            length += res * (1.4142135623730951 if dr and dc else 1.0)
            cells.append((row, col))

    def trace(self, xy: ArrayLike, max_length_m: float = 40.0) -> tuple[NDArray[np.float64], bool] | None:
        """The route from ``xy``: (K, 2) world points (``xy`` itself, then the cell centres downhill
        from its snapped cell, at most ``max_length_m`` of them) and whether it reaches an end;
        None when no reached cell lies near ``xy``."""
        point = np.asarray(xy, dtype=np.float64).reshape(2)
        cell = self.snap(point)
        if cell is None:
            return None
        cells, reaches = self.cells_from(*cell, max_length_m)
        points = np.empty((len(cells) + 1, 2))
        points[0] = point
        points[1:] = [self.centre(r, c) for r, c in cells]
        return points, reaches

    def clear(self, a_xy: ArrayLike, b_xy: ArrayLike, skip_m: float = _CLEAR_SKIP_M) -> bool:
        """Whether the straight segment a -> b crosses only enterable coarse cells (samples every
        0.25 m and b itself; none within ``skip_m`` of a)."""
        a = np.asarray(a_xy, dtype=np.float64)
        b = np.asarray(b_xy, dtype=np.float64)
        length = float(math.hypot(b[0] - a[0], b[1] - a[1]))
        if length <= skip_m:
            return True
        n = max(1, math.ceil(length / _CLEAR_STEP_M))
        t = np.arange(1, n + 1) / n
        t = t[t * length > skip_m]
        points = a + t[:, None] * (b - a)
        res, (x0, y0) = self.grid.resolution_m, self.grid.origin_m
        rows = np.floor((points[:, 1] - y0) / res).astype(np.int64)
        cols = np.floor((points[:, 0] - x0) / res).astype(np.int64)
        shape = self.grid.cost.shape
        if rows.min() < 0 or cols.min() < 0 or rows.max() >= shape[0] or cols.max() >= shape[1]:
            return False
        return bool(np.isfinite(self.grid.cost[rows, cols]).all())


_GRIDS: OrderedDict[tuple, routes._Grid] = OrderedDict()
_FIELDS: OrderedDict[tuple, RouteField] = OrderedDict()


def _cached(cache: OrderedDict, key: tuple, build, size: int):
    """``cache[key]``, built by ``build()`` on a miss; the least recently used beyond ``size`` go."""
    value = cache.get(key)
    if value is None:
        value = cache[key] = build()
        while len(cache) > size:
            cache.popitem(last=False)
    else:
        cache.move_to_end(key)
    return value


def _end_tiers(
    world: World,
    grid: routes._Grid,
    goal_index: int,
    goal_radius_m: float,
    arrive_margin_m: float,
    camera_height_m: float,
) -> list[NDArray[np.int64]]:
    """The end sets to try, best first (module docstring): near with a view of the goal, within the
    goal radius with a view, then ``shortest_path``'s ends. Empty sets are left out."""
    goal_xy = np.asarray(world.objects[goal_index].position_m[:2], dtype=np.float64)
    cells = grid.cells_near(goal_xy, goal_radius_m)
    if len(cells) == 0:
        return []
    centres = grid.centres(cells)
    distance = np.linalg.norm(centres - goal_xy, axis=1)
    sees = np.array(
        [
            goal_visible(
                world,
                goal_index,
                forward_camera_pose(
                    pose_from_xy_yaw(x, y, 0.0, z_m=world.ground_at_point(x, y)), camera_height_m
                ),
                max_range_m=goal_radius_m + 1.0,
                require_view=False,
            )
            for x, y in centres
        ],
        dtype=bool,
    )
    near = distance <= max(goal_radius_m - arrive_margin_m, 0.0)
    tiers = [cells[sees & near], cells[sees], cells]
    out: list[NDArray[np.int64]] = []
    for tier in tiers:
        if len(tier) and not any(np.array_equal(t, tier) for t in out):
            out.append(tier)
    return out


# -- pure pursuit ---------------------------------------------------------------------------------


def _project(points: NDArray[np.float64], along: NDArray[np.float64], xy, max_along_m: float) -> float:
    """Arc length of the point of the polyline nearest to ``xy``, over the segments that start at
    most ``max_along_m`` along it."""
    p0, p1 = points[:-1], points[1:]
    n = max(1, int(np.searchsorted(along[:-1], max_along_m, side="right")))
    p0, p1 = p0[:n], p1[:n]
    d = p1 - p0
    lengths2 = np.einsum("ij,ij->i", d, d)
    rel = np.asarray(xy, dtype=np.float64) - p0
    t = np.clip(np.einsum("ij,ij->i", rel, d) / np.where(lengths2 > 0.0, lengths2, 1.0), 0.0, 1.0)
    distance2 = np.einsum("ij,ij->i", rel - t[:, None] * d, rel - t[:, None] * d)
    i = int(np.argmin(distance2))
    return float(along[i] + t[i] * math.sqrt(lengths2[i]))


def _point_at(points: NDArray[np.float64], along: NDArray[np.float64], s: float) -> NDArray[np.float64]:
    return np.array([np.interp(s, along, points[:, 0]), np.interp(s, along, points[:, 1])])


def pursuit_point(
    route_xy: ArrayLike,
    xy: ArrayLike,
    lookahead_m: float = 5.0,
    *,
    clear=None,
    min_lookahead_m: float = 1.0,
    step_m: float = 0.5,
    from_along_m: float = 0.0,
    window_m: float = math.inf,
) -> tuple[NDArray[np.float64], float, float]:
    """Pure pursuit on a polyline: (target point, arc length of ``xy``'s projection, route length).

    ``xy`` is projected on the segments that start within ``window_m`` past ``from_along_m``; the
    target is the route point ``lookahead_m`` further on (clipped to the route's end) or, when
    ``clear(xy, point)`` is given and says no, the farthest point nearer in ``step_m`` steps that it
    accepts, at least ``min_lookahead_m`` ahead (taken untested when none is accepted).
    """
    points = np.asarray(route_xy, dtype=np.float64).reshape(-1, 2)
    if len(points) == 1:
        return points[0].copy(), 0.0, 0.0
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    total = float(along[-1])
    s0 = _project(points, along, xy, from_along_m + window_m)
    nearest = min(s0 + min_lookahead_m, total)
    s = min(s0 + lookahead_m, total)
    while s > nearest + 1e-9:
        target = _point_at(points, along, s)
        if clear is None or clear(xy, target):
            return target, s0, total
        s = max(s - step_m, nearest)
    return _point_at(points, along, nearest), s0, total


# -- one capture's route ----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CapturedRoute:
    """The ground-truth route traced at one capture, with the capture-time odometry offset."""

    stamp_s: float
    route_xy: NDArray[np.float64]
    """(K, 2) world points, from the true capture position."""
    reaches_goal: bool
    capture_xy: NDArray[np.float64]
    """True capture position."""
    odom_yaw_offset_rad: float
    """Odometry yaw minus true yaw at the capture (0 without drift)."""
    world_from_odom: NDArray[np.float64]
    """(3, 3) planar homogeneous transform odometry -> world at the capture (identity without drift)."""

    def to_world(self, odom_xy: ArrayLike) -> NDArray[np.float64]:
        x, y = (float(v) for v in np.asarray(odom_xy, dtype=np.float64).reshape(2))
        m = self.world_from_odom
        return np.array([m[0, 0] * x + m[0, 1] * y + m[0, 2], m[1, 0] * x + m[1, 1] * y + m[1, 2]])

    def to_odom_yaw(self, world_yaw_rad: float) -> float:
        return float(wrap_angle(world_yaw_rad + self.odom_yaw_offset_rad))


@dataclass(frozen=True, kw_only=True, eq=False)
class RouteResult(PerceptionResult):
    """``oracle-route``'s "perception" result: the frame and the route traced at its capture pose
    (no model outputs: those fields are None)."""

    route: CapturedRoute | None = None
    """None when the capture pose was off the route field."""


def _true_planar_pose(obs: Observation) -> tuple[NDArray[np.float64], float]:
    """(x, y) and yaw of the frame's true pose: ``extras["world_from_cam_gt"]`` when the simulator
    attached it, else the odometry pose."""
    true_cam = obs.extras.get("world_from_cam_gt") if obs.extras else None
    if true_cam is not None:
        pose = check_pose(true_cam, "world_from_cam_gt")
        return pose[:2, 3].copy(), camera_yaw(pose)
    return obs.world_from_base[:2, 3].copy(), yaw_of(obs.world_from_base)


class RouteOracle:
    """The ground-truth route of one episode (world, goal, platform), traced per capture.

    The field is built at the first capture (which fixes the end tier and the camera height, see
    the module docstring) and shared through a per-process cache.
    """

    def __init__(
        self,
        world: World,
        goal_index: int,
        platform: str,
        *,
        resolution_m: float = 1.0,
        goal_radius_m: float = 3.0,
        arrive_margin_m: float = 0.5,
        trace_m: float = 40.0,
        lookahead_m: float = 5.0,
    ) -> None:
        if not isinstance(world, World):
            raise TypeError(f"world must be a World, actual type: {type(world).__name__}")
        if isinstance(goal_index, bool) or not isinstance(goal_index, (int, np.integer)):
            raise TypeError(f"goal_index must be an int, actual type: {type(goal_index).__name__}")
        if not 0 <= goal_index < len(world.objects):
            raise ValueError(f"goal_index must be in [0, {len(world.objects)}), actual value: {goal_index}")
        if platform not in PLATFORMS:
            raise ValueError(f"platform must be one of {sorted(PLATFORMS)}, actual value: {platform!r}")
        for name, value in (
            ("goal_radius_m", goal_radius_m),
            ("trace_m", trace_m),
            ("lookahead_m", lookahead_m),
        ):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, actual value: {value}")
        if not (math.isfinite(arrive_margin_m) and 0.0 <= arrive_margin_m < goal_radius_m):
            raise ValueError(
                f"arrive_margin_m must be in [0, goal_radius_m), actual value: {arrive_margin_m}"
            )
        routes._factor(world, resolution_m)  # a multiple of the world's cell (ValueError otherwise)
        self.world, self.goal_index, self.platform = world, int(goal_index), platform
        self.resolution_m, self.goal_radius_m, self.arrive_margin_m = (
            resolution_m,
            goal_radius_m,
            arrive_margin_m,
        )
        self.trace_m, self.lookahead_m = trace_m, lookahead_m
        self.field: RouteField | None = None

    def grid(self) -> routes._Grid:
        key = (self.world, self.platform, self.resolution_m)
        return _cached(
            _GRIDS,
            key,
            lambda: routes._grid(self.world, self.platform, self.resolution_m, unit_cost=False),
            _GRID_CACHE_SIZE,
        )

    def field_for(self, start_xy: ArrayLike, camera_height_m: float) -> RouteField | None:
        """The field (built on the first call): the first end tier that reaches ``start_xy``, else
        the last tier's; None when the goal has no enterable cell near it."""
        if self.field is not None:
            return self.field
        grid = self.grid()
        height = round(float(camera_height_m), 3)
        tiers = _end_tiers(
            self.world, grid, self.goal_index, self.goal_radius_m, self.arrive_margin_m, height
        )
        field = None
        for i, ends in enumerate(tiers):
            key = (self.world, self.platform, self.resolution_m, self.goal_index, self.goal_radius_m,
                   self.arrive_margin_m, height, i)  # fmt: skip
            field = _cached(_FIELDS, key, lambda ends=ends: RouteField.build(grid, ends), _FIELD_CACHE_SIZE)
            if field.snap(start_xy) is not None:
                break
        self.field = field
        return field

    def capture(self, obs: Observation) -> CapturedRoute | None:
        """The route traced from the frame's true capture pose (None off the field)."""
        xy, yaw = _true_planar_pose(obs)
        base = obs.world_from_base
        height = float(obs.world_from_cam[2, 3] - base[2, 3])
        field = self.field_for(xy, height if height > 0.0 else 1.0)
        traced = None if field is None else field.trace(xy, self.trace_m)
        if traced is None:
            return None
        points, reaches = traced
        odom_xy, odom_yaw = base[:2, 3], yaw_of(base)
        offset = float(wrap_angle(odom_yaw - yaw))
        c, s = math.cos(-offset), math.sin(-offset)  # world_from_odom rotates by -offset
        world_from_odom = np.array(
            [
                [c, -s, xy[0] - (c * odom_xy[0] - s * odom_xy[1])],
                [s, c, xy[1] - (s * odom_xy[0] + c * odom_xy[1])],
                [0.0, 0.0, 1.0],
            ]
        )
        if offset == 0.0 and np.array_equal(odom_xy, xy):  # no drift: exactly the identity
            world_from_odom = np.eye(3)
        points.setflags(write=False)
        return CapturedRoute(
            stamp_s=obs.stamp_s,
            route_xy=points,
            reaches_goal=reaches,
            capture_xy=xy,
            odom_yaw_offset_rad=offset,
            world_from_odom=world_from_odom,
        )

    def target(self, route: CapturedRoute, world_xy: ArrayLike, from_along_m: float = 0.0):
        """``pursuit_point`` on a captured route from a world position, corner-safe."""
        return pursuit_point(
            route.route_xy,
            world_xy,
            self.lookahead_m,
            clear=None if self.field is None else self.field.clear,
            from_along_m=from_along_m,
            window_m=_PROJECTION_WINDOW_M,
        )

    def direction(self, route: CapturedRoute) -> float:
        """The route direction at the capture pose, as an odometry-frame world yaw."""
        target, _, _ = self.target(route, route.capture_xy)
        dx, dy = target[0] - route.capture_xy[0], target[1] - route.capture_xy[1]
        if math.hypot(dx, dy) < 1e-9:  # at the route's end: towards the goal
            goal = self.world.objects[self.goal_index].position_m
            dx, dy = goal[0] - route.capture_xy[0], goal[1] - route.capture_xy[1]
        return route.to_odom_yaw(math.atan2(dy, dx))


# -- the policies ---------------------------------------------------------------------------------


class OracleRoutePolicy(Policy):
    """``oracle-route``: follow the ground-truth route under every method's timing (module docstring)."""

    def __init__(
        self,
        name: str,
        config: TaricConfig,
        perception: Perception,
        rng: np.random.Generator,
        oracle: RouteOracle,
    ) -> None:
        super().__init__(name, config, perception, rng)
        if not isinstance(oracle, RouteOracle):
            raise TypeError(f"oracle must be a RouteOracle, actual type: {type(oracle).__name__}")
        self.oracle = oracle
        self._route: CapturedRoute | None = None
        self._along_m = 0.0
        self._steps = 0
        self._stamp_s = 0.0
        self._off_field = 0
        self._pending = False

    def reset(self, instruction: str | Phrases) -> Phrases:
        """Start an episode: clear the route; the instruction is not parsed (no model call)."""
        if isinstance(instruction, Phrases):
            phrases = instruction
        elif isinstance(instruction, str) and instruction.strip():
            phrases = Phrases(goal=instruction.strip(), exploration=instruction.strip())
        else:
            raise ValueError(f"instruction must be a non-empty str, actual value: {instruction!r}")
        self.phrases, self._parse_failed = phrases, False
        self._route, self._along_m, self._steps, self._off_field = None, 0.0, 0, 0
        self._stamp_s, self._pending = 0.0, False
        return phrases

    def perceive(self, obs: Observation) -> RouteResult:
        """The route traced at the frame's true capture pose; no perception call."""
        if self.phrases is None:
            raise RuntimeError("call reset(instruction) before perceive()")
        if not isinstance(obs, Observation):
            raise TypeError(f"obs must be an Observation, actual type: {type(obs).__name__}")
        self._pending = True
        return RouteResult(
            obs=obs,
            exploration_boxes=None,
            exploration_scores=None,
            region=image_box(obs.camera),
            pyramid_scores=None,
            sector_scores=None,
            route=self.oracle.capture(obs),
        )

    def update(self, result: PerceptionResult) -> Guidance:
        """Apply the route of a capture (a capture off the field keeps the previous route)."""
        if not isinstance(result, RouteResult):
            raise TypeError(f"result must be a RouteResult, actual type: {type(result).__name__}")
        if self.phrases is None or not self._pending:
            raise RuntimeError("call reset(instruction) and perceive(obs) before update()")
        self._steps += 1
        self._stamp_s = result.obs.stamp_s
        if result.route is None:
            self._off_field += 1
        else:
            self._route, self._along_m = result.route, 0.0
        return self.guide(result.obs.world_from_base)

    def guide(self, world_from_base: np.ndarray) -> Guidance:
        """Pure pursuit along the latest applied route from the current odometry pose."""
        base = check_pose(world_from_base, "world_from_base")
        if self._steps == 0:
            raise RuntimeError("guide() needs at least one update(); call act() or update() first")
        route = self._route
        if route is None:  # no route yet: stop, as any method without an executable heading
            return _guidance(self._stamp_s, None, None)
        xy = route.to_world(base[:2, 3])
        target, along, total = self.oracle.target(route, xy, self._along_m)
        self._along_m = max(self._along_m, along)
        distance = math.hypot(target[0] - xy[0], target[1] - xy[1])
        if route.reaches_goal and total - along < _STOP_AT_END_M and distance < _STOP_AT_END_M:
            return _guidance(route.stamp_s, None, None, stop=True)  # the route's end: arrived
        heading = route.to_odom_yaw(math.atan2(target[1] - xy[1], target[0] - xy[0]))
        return _guidance(route.stamp_s, heading, heading)

    @property
    def stats(self) -> PolicyStats:
        """Results applied (all in mode "oracle"); no perception, so no perception failures."""
        return PolicyStats(steps=self._steps, modes=Counter({"oracle": self._steps} if self._steps else {}))

    @property
    def off_field_captures(self) -> int:
        """Captures whose pose snapped to no cell of the route field (the previous route was kept)."""
        return self._off_field


_EMPTY_BOOL = np.zeros(0, dtype=bool)
_EMPTY_FLOAT = np.zeros(0, dtype=np.float64)
_EMPTY_BOOL.setflags(write=False)
_EMPTY_FLOAT.setflags(write=False)


def _guidance(
    stamp_s: float, heading: float | None, bearing: float | None, *, stop: bool = False
) -> Guidance:
    return Guidance(
        stop=stop,
        stamp_s=stamp_s,
        visible=False,
        mode="oracle",
        bearing_rad=bearing,
        heading_rad=heading,
        turn_in_place=False,
        turn_target_rad=None,
        focus_px=None,
        memory_mean=None,
        memory_uncertainty=None,
        cone_half_angle_rad=None,
        traversable=_EMPTY_BOOL,
        sector_mean=_EMPTY_FLOAT,
        sector_std=_EMPTY_FLOAT,
    )


class TaricOracleExplorationPolicy(TaricPolicy):
    """``taric-oracle-exploration``: TARIC whose exploration bearing is the ground-truth route
    direction at the capture pose (module docstring); everything else is TARIC's."""

    def __init__(
        self,
        name: str,
        config: TaricConfig,
        perception: Perception,
        rng: np.random.Generator,
        oracle: RouteOracle,
    ) -> None:
        super().__init__(name, config, perception, rng)
        if not isinstance(oracle, RouteOracle):
            raise TypeError(f"oracle must be a RouteOracle, actual type: {type(oracle).__name__}")
        self.oracle = oracle

    def perceive(self, obs: Observation) -> PerceptionResult:
        """TARIC's perception calls, then the route direction as the exploration bearing."""
        result = super().perceive(obs)
        route = self.oracle.capture(obs)
        if route is None:
            return result
        return replace(result, exploration_bearing_rad=self.oracle.direction(route))


def make_reference(
    name: str,
    config: TaricConfig,
    perception: Perception,
    rng: np.random.Generator,
    *,
    world: World,
    goal_index: int,
    platform: str,
) -> Policy:
    """The reference ``name`` (one of ``REFERENCES``) on the ground truth of (world, goal)."""
    oracle = RouteOracle(world, goal_index, platform)
    if name == "oracle-route":
        return OracleRoutePolicy(name, config, perception, rng, oracle)
    if name == "taric-oracle-exploration":
        return TaricOracleExplorationPolicy(name, config, perception, rng, oracle)
    raise ValueError(f"unknown reference {name!r}; valid references: {', '.join(REFERENCES)}")
