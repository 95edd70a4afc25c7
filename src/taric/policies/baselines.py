"""The paper's baselines as mechanism re-implementations on TARIC's own perception.

These are **not** the original models (NaviLLM, StreamVLN, EzReal, GPT-4o+GeNIE, NoMaD): none of
their networks or code runs here. Each class reproduces the *guidance mechanism* of its namesake
on the very same perception results as TARIC (``TaricNavigator.perceive``: exploration tiles, the
EzReal goal pyramid inside the top-K exploration region, N sector scores), so that a comparison
measures the mechanism, not the model behind it. ``docs/baselines.md`` sets each one beside the
released system it stands in for.

* ``navillm-style`` (:class:`NaviLLMStylePolicy`): the frame-wise VLM baseline of the paper
  ("frame-wise VLM direction prediction"): each frame's own goal or exploration bearing, no memory.
  NaviLLM itself keeps an episode history and a graph of visited and unvisited viewpoints with
  backtracking; that is not reproduced (our perception has no panoramic viewpoints to make graph
  nodes of, and the paper's table characterises the baseline as frame-wise).
* ``streamvln-style`` (:class:`StreamVLNStylePolicy`): StreamVLN's released agent keeps a sliding
  window of recent frames plus memory frames sampled over the whole episode, interleaved with its
  own actions; here a world-frame history of the same shape (the last ``window`` frames and
  ``memory_frames`` evenly sampled older ones), each frame with its capture pose, and a
  motion-aware readout (the goal point triangulated from the goal rays of the history).
* ``ezreal-style`` (:class:`EzRealStylePolicy`): EzReal's keyframe heading memory with TARIC's
  modules lent: the fine focus pixel as the goal bearing and the exploration cue before any
  keyframe.
* ``ezreal-native`` (:class:`EzRealNativePolicy`): EzReal's released mechanism: the goal bearing is
  one of three angles (the best coarse tile's column of a whole-image 2x3 grid), the memory the
  circular mean of the last 5 keyframe headings, straight ahead before any keyframe.
* ``genie-style`` (:class:`GenieStylePolicy`): goal localisation passed to a traversability-aware
  chooser that, like GeNIE's planner, groups the feasible directions into branches and takes the
  branch nearest the goal direction (its safest sector when the goal's own sector is blocked).
* ``nomad-style`` (:class:`NoMaDStylePolicy`): NoMaD's undirected exploration with TARIC's modules
  lent: a held exploratory heading, and homing on the goal when the text goal is recognised nearby.
* ``nomad-native`` (:class:`NoMaDNativePolicy`): NoMaD's released exploration: a fresh heading among
  the traversable sectors at every perception update, no held heading, no text goal.

Decisions shared by every baseline (the paper does not describe them; each is chosen so that no
baseline is weaker than a fair, sensible version of its mechanism):

* **Cues.** The goal bearing is the navigator's: the goal pyramid fused and gated by the
  visibility test (tau_vis), the focus pixel back-projected (``ezreal-native`` maps the focus
  pixel to its whole-image coarse column, see there). The exploration bearing is the navigator's
  too: the centre ray of the top exploration tile, straight ahead when that call failed. A
  perception failure degrades a baseline exactly as it degrades TARIC, and is counted in
  ``stats`` the same way.
* **Traversability.** Every baseline reads the same sector profile as TARIC (EMA mean, recent
  std, mu - lambda sigma >= tau_trav, restarted when the camera turns past ``reset_yaw_rad``).
  The originals avoid obstacles through learned actions or a planner; without any feasibility
  check a baseline would simply drive into the first lake and be taken over, which measures
  nothing about its guidance. So the re-grounding and memory baselines (navillm, streamvln, both
  ezreal) and NoMaD-style's goal homing ground their bearing with TARIC's own operator G (keep a
  traversable bearing, else snap to the closest traversable sector); GeNIE-style replaces G with
  its branch chooser, because its feasibility handling is the mechanism under test; both NoMaD
  variants explore among the traversable sectors, their own collision avoidance. The comparison
  thus isolates the bearing source and its memory, which is what the paper's claims (i) and (ii)
  are about, and claim (iii) through GeNIE-style.
* **Guidance semantics** are the navigator's: a bearing is grounded relative to the capture
  camera's yaw; a bearing outside the field of view turns the robot in place towards it; when no
  sector is traversable ``heading_rad`` is None and the robot turns in place by one field of view
  towards the bearing's side, which starts a detour (the side is latched; an out-of-view bearing
  is then grounded instead of turned back to) that ends when a bearing in view is traversable as
  it is. Guidance is always read out from the latest integrated frame: a baseline's bearing is a
  world (odometry) yaw fixed at that frame, as the command of an egocentric policy is issued
  once per frame, not re-applied at every readout.
* **Stale views** as the navigator's (``CueConfig.stale_view_rad``): a frame without a visible
  goal captured facing more than 45 deg from the last commanded heading is ignored for guidance
  (never two in a row); an ignored frame enters no baseline's memory either.
* **Self-stop** (``taric.config.StopConfig``, the same as TARIC's frame cue): a baseline judges
  that it has arrived from the goal's apparent size and position in its latest frame, the foot of
  a standing goal in the fine tiles (``taric.cues.apparent_goal_point``), carried to the current
  pose by odometry; it stops when that point is within ``StopConfig.range_m``. (TARIC reads the
  range from its memory's belief where the belief agrees with the frame; the baselines have no
  such belief.) ``nomad-native`` never stops: NoMaD's exploration cannot read a text goal, so
  it has nothing to judge arrival by.
* **Randomness** only from the policy's ``rng`` (the NoMaD variants' exploratory headings); the
  others are deterministic functions of their perception results.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections import Counter, deque
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from taric.config import TaricConfig
from taric.geometry import PinholeCamera, camera_yaw, check_pose, relative_to_camera, wrap_angle
from taric.navigator import NavigatorStats, StaleViewFilter
from taric.perception.base import Perception
from taric.policies.base import Policy, PolicyStats
from taric.reading import FrameCues, PerceptionResult, grounded_guidance, read_cues, stop_range_m
from taric.traversability import (
    DetourGrounding,
    TraversabilityProfile,
    ground_bearing,
    sector_centers_rad,
    sector_index,
)
from taric.types import Guidance, Mode

__all__ = [
    "EzRealNativeConfig",
    "EzRealNativePolicy",
    "EzRealStyleConfig",
    "EzRealStylePolicy",
    "FrameCues",
    "GenieStylePolicy",
    "HistoryEntry",
    "NaviLLMStylePolicy",
    "NoMaDNativePolicy",
    "NoMaDStyleConfig",
    "NoMaDStylePolicy",
    "StreamVLNStyleConfig",
    "StreamVLNStylePolicy",
    "sector_branches",
]


class _BaselinePolicy(Policy):
    """Shared machinery: cue reading, the sector profile, grounding, stats (module docstring).

    A subclass implements ``_integrate(cues)`` (its memory update, once per frame that is not a
    stale view) and ``_bearing(cues)`` -> (mode, world-yaw bearing), read out by ``guide``, and
    may replace ``_select`` (the grounding rule).
    """

    def __init__(
        self, name: str, config: TaricConfig, perception: Perception, rng: np.random.Generator
    ) -> None:
        super().__init__(name, config, perception, rng)
        self._profile: TraversabilityProfile | None = None
        self._centers_rad = np.zeros(0)
        self._hfov_rad = math.nan
        self._reset_yaw_rad = math.nan
        self._stats = NavigatorStats()
        self._cues: FrameCues | None = None
        self._grounding: DetourGrounding | None = None
        self._stale_views = StaleViewFilter(config.cues.stale_view_rad)

    # -- hooks of Policy ----------------------------------------------------------------------

    def _on_reset(self) -> None:
        self._stats = NavigatorStats()
        if self._parse_failed:
            self._stats.failures["parse"] += 1
        self._cues = None
        if self._grounding is not None:
            self._grounding.reset()
        self._stale_views.reset()
        if self._profile is not None:
            self._profile.reset()
        self._clear()

    def _on_camera(self, camera: PinholeCamera) -> None:
        trav = self.config.traversability
        self._hfov_rad = camera.hfov_rad
        self._grounding = DetourGrounding(camera.hfov_rad)
        self._centers_rad = sector_centers_rad(camera.hfov_rad, trav.n_sectors)
        self._reset_yaw_rad = trav.reset_yaw_rad or camera.hfov_rad / trav.n_sectors
        self._profile = TraversabilityProfile(trav.n_sectors, trav)

    # -- the Policy interface -----------------------------------------------------------------

    def update(self, result: PerceptionResult) -> Guidance:
        """Read the frame's cues, fold its sector scores in, update the method's memory, guide."""
        self._check_result(result)
        cues = self.read_cues(result)
        self._stats.steps += 1
        self._stats.failures.update(result.failures)
        if self._stale_views.skip(cues.world_from_cam, cues.visible, self._cues is not None):
            # as TaricNavigator: the robot keeps executing its command
            self._stats.stale_views += 1
            guidance = self.guide(result.obs.world_from_base)
            self._stats.modes[guidance.mode] += 1
            return guidance
        self._stats.visible_steps += int(cues.visible)
        assert self._profile is not None  # _check_result raised unless the camera, so it, is known
        self._profile.update_facing(
            result.sector_scores, camera_yaw(cues.world_from_cam), self._reset_yaw_rad
        )
        self._integrate(cues)
        self._cues = cues
        guidance = self.guide(result.obs.world_from_base)
        self._stats.modes[guidance.mode] += 1
        return guidance

    def guide(self, world_from_base: NDArray[np.float64]) -> Guidance:
        """The method's bearing from the latest frame, grounded in that frame's sector profile."""
        check_pose(world_from_base, "world_from_base")
        cues = self._cues
        if cues is None or self._profile is None:
            raise RuntimeError("guide() needs at least one update(); call act() or update() first")
        mode, bearing = self._bearing(cues)
        traversable = self._profile.traversable_mask()
        heading, turn, target = self._ground(bearing, traversable, cues.world_from_cam)
        self._stale_views.commanded(heading, turn, target)
        return grounded_guidance(
            cues,
            mode,
            bearing,
            (heading, turn, target),
            self._profile,
            traversable,
            stop=self.arrived(cues, world_from_base),
        )

    def arrived(self, cues: FrameCues, world_from_base: NDArray[np.float64]) -> bool:
        """The self-stop (module docstring): the latest frame's apparent goal point lies within
        ``StopConfig.range_m`` of the robot's current pose."""
        stop = self.config.stop
        return stop.enabled and stop_range_m(cues.goal_point_xy, world_from_base) <= stop.range_m

    @property
    def stats(self) -> PolicyStats:
        """Counters since ``reset`` (a snapshot), with the instruction parse failure."""
        return PolicyStats(
            steps=self._stats.steps,
            visible_steps=self._stats.visible_steps,
            failures=Counter(self._stats.failures),
            modes=Counter(self._stats.modes),
            stale_views=self._stats.stale_views,
        )

    # -- method-specific ----------------------------------------------------------------------

    def _clear(self) -> None:
        """Forget the method's memory (at ``reset``)."""

    def _integrate(self, cues: FrameCues) -> None:
        """Fold one frame's cues into the method's memory."""

    @abstractmethod
    def _bearing(self, cues: FrameCues) -> tuple[Mode, float]:
        """(mode, world-yaw bearing) from the latest frame and the memory."""

    def _select(self, rel_rad: float, traversable: NDArray[np.bool_]) -> float | None:
        """Camera-relative heading for a camera-relative bearing: TARIC's grounding operator G."""
        width = self._hfov_rad / len(self._centers_rad)
        return ground_bearing(rel_rad, self._centers_rad, traversable, sector_width_rad=width)

    # -- shared parts -------------------------------------------------------------------------

    def read_cues(self, result: PerceptionResult) -> FrameCues:
        """The cues of one perception result (``taric.reading.read_cues``, as ``TaricNavigator``)."""
        return read_cues(result, result.obs.camera, self.config.cues, self.config.stop)

    def _ground(
        self, bearing_rad: float, traversable: NDArray[np.bool_], world_from_cam: NDArray[np.float64]
    ) -> tuple[float | None, bool, float | None]:
        """(heading, turn_in_place, turn_target) with the navigator's semantics (module docstring)."""
        assert self._grounding is not None
        return self._grounding.ground(bearing_rad, world_from_cam, lambda rel: self._select(rel, traversable))


def _unit(yaw_rad: float) -> NDArray[np.float64]:
    return np.array([math.cos(yaw_rad), math.sin(yaw_rad)])


def _circular_mean(yaws_rad: list[float], weights: list[float] | None = None) -> float | None:
    """The (weighted) circular mean of yaws: the direction of the summed unit vectors; None when
    they cancel out (resultant below 1e-9)."""
    w = np.ones(len(yaws_rad)) if weights is None else np.asarray(weights, dtype=np.float64)
    total = (w[:, None] * np.array([_unit(yaw) for yaw in yaws_rad])).sum(axis=0)
    if math.hypot(total[0], total[1]) < 1e-9:
        return None
    return math.atan2(total[1], total[0])


def _require_int(name: str, value: object, minimum: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, actual value: {value!r}")


# -- NaviLLM-style --------------------------------------------------------------------------------


class NaviLLMStylePolicy(_BaselinePolicy):
    """The paper's frame-wise VLM baseline ("frame-wise VLM direction prediction"), named after
    NaviLLM.

    Each frame is independent: the goal bearing when the goal cue passes the gate, else the
    exploration bearing of the same frame; nothing of earlier frames is kept (beyond the shared
    sector profile). Grounded with G (module docstring). When the cue vanishes the bearing jumps
    to whatever the current frame's exploration cue says: the heading flips and drift of the
    paper's result (i).

    NaviLLM itself is not frame-wise: it keeps the episode's history and a graph of visited and
    unvisited viewpoints, and may backtrack to an unvisited one. That is not reproduced, because
    our perception has no panoramic viewpoints to make graph nodes of (one forward camera, no
    discrete navigable viewpoints), and because the paper's table characterises this baseline as
    frame-wise; it is the frame-wise VLM baseline, under NaviLLM's name.
    """

    def _bearing(self, cues: FrameCues) -> tuple[Mode, float]:
        return ("goal" if cues.visible else "exploration"), cues.cue_bearing_rad


# -- StreamVLN-style -------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class StreamVLNStyleConfig:
    """The world-frame history of ``streamvln-style`` and its goal estimator."""

    window: int = 32
    """Perception frames of the sliding window, the newest included (StreamVLN: ``num_frames``,
    32)."""
    memory_frames: int = 8
    """Older frames (evicted from the window) sampled evenly over the whole episode
    (StreamVLN: ``num_history``, 8); 0 keeps the window only."""
    min_ray_spread_rad: float = math.radians(10.0)
    """Conditioning threshold of the triangulation: the goal rays of the history are intersected
    only when they spread by at least this much, i.e. when the smallest eigenvalue of
    A = mean(I - u_i u_i^T) (u_i the unit ray directions; the eigenvalue is sin^2(delta / 2) for
    two rays delta apart, and 0 for parallel rays) is at least sin^2(min_ray_spread_rad / 2).
    Project decision: a goal bearing is read through a fine goal tile, about 5 deg wide in the
    goal region, so it is good to about +-2.5 deg; the range of an intersection errs by about
    bearing error / spread, and 10 deg keeps that near a quarter of the range. Below it (a straight
    approach: the rays are nearly parallel) the circular mean is used."""
    recency_decay: float = 0.8
    """Weight factor per perception frame of age in the circular-mean fallback: the newest goal
    observation weighs 1, one k frames older recency_decay**k. Project decision: the direction to
    the goal changes as the robot moves, so recent bearings are the relevant ones; 0.8 halves a
    weight in about 3 frames (9 s at the paper's 2.8 s per update). 1 is the unweighted mean."""

    def __post_init__(self) -> None:
        _require_int("window", self.window, 1)
        _require_int("memory_frames", self.memory_frames, 0)
        if not 0.0 < self.min_ray_spread_rad <= math.pi / 2:
            raise ValueError(
                f"min_ray_spread_rad must be in (0, pi/2], actual value: {self.min_ray_spread_rad}"
            )
        if not 0.0 < self.recency_decay <= 1.0:
            raise ValueError(f"recency_decay must be in (0, 1], actual value: {self.recency_decay}")


@dataclass(frozen=True, kw_only=True)
class HistoryEntry:
    """One perception frame in the ``streamvln-style`` history (odometry frame)."""

    index: int
    """The frame's number among the integrated frames of the episode, from 0."""
    x_m: float
    """Capture position x: where the frame's bearing ray starts (the camera's ground position;
    the base position for a camera mounted above the base, as on both platforms here)."""
    y_m: float
    """Capture position y."""
    yaw_rad: float
    """Capture camera yaw."""
    bearing_rad: float
    """The frame's own bearing as a world yaw: the goal bearing of a goal observation, else the
    exploration bearing."""
    goal: bool
    """Whether the frame observed the goal (the cue passed the gate)."""


def _triangulate(entries: list[HistoryEntry], min_spread_rad: float) -> NDArray[np.float64] | None:
    """The least-squares intersection of the entries' bearing rays (the point minimising the sum
    of squared perpendicular distances to the rays' lines), or None when the rays spread by less
    than ``min_spread_rad`` (``StreamVLNStyleConfig.min_ray_spread_rad``), or the point is not in
    front of every ray (rays that diverge, e.g. a misdetection among them)."""
    if len(entries) < 2:
        return None
    origins = np.array([[e.x_m, e.y_m] for e in entries])
    directions = np.array([_unit(e.bearing_rad) for e in entries])
    projectors = np.eye(2)[None] - directions[:, :, None] * directions[:, None, :]
    a = projectors.mean(axis=0)
    b = np.einsum("nij,nj->i", projectors, origins) / len(entries)
    if float(np.linalg.eigvalsh(a)[0]) < math.sin(min_spread_rad / 2.0) ** 2:
        return None
    point = np.linalg.solve(a, b)
    if np.any(np.einsum("ni,ni->n", point[None] - origins, directions) <= 0.0):
        return None
    return point


class StreamVLNStylePolicy(_BaselinePolicy):
    """A world-frame sliding window plus episode memory frames (StreamVLN: a streaming video VLN
    model whose context is a window of recent frames, memory frames sampled over the episode, and
    its own actions).

    History: every integrated frame becomes a ``HistoryEntry`` (capture position and camera yaw,
    the frame's bearing as a world yaw, whether it observed the goal) in the odometry frame. The
    history read out is the last ``window`` entries plus ``memory_frames`` entries sampled evenly
    from the older (evicted) ones: with n evicted, those of positions i * n // m for
    i = 0 .. m - 1 (all when n <= m). Deterministic, no rng; this is StreamVLN's
    ``slice(0, t0, t0 // num_history)`` of the frames before the window, taken to exactly m
    frames. StreamVLN resets its window every 32 frames; a continuously sliding one is the same
    context without the periodic cut. The evicted entries are all kept, so the sample spans the
    whole episode (a few numbers a frame).

    Why a world frame: StreamVLN sees its own actions interleaved with its frames, so it knows how
    it turned and moved since an observation; the stand-in gets that knowledge from odometry (a
    robot-relative history never corrected for the robot's turns overshoots and swings around a
    goal).

    Readout: with the goal visible in the latest frame, its goal bearing ("goal"). Else, when the
    history holds goal observations ("memory"): the bearing from the latest capture position
    toward the goal point triangulated from their rays (``_triangulate``; all rays weigh the
    same: the goal does not move and odometry is consistent), or, when the rays are too close to
    parallel to intersect well, the recency-weighted circular mean of their bearings
    (``StreamVLNStyleConfig.recency_decay``; a world direction, which the robot's own turns do not
    change; should it cancel out, the newest bearing). A goal observation neither in the window
    nor among the sampled memory frames is forgotten, as in StreamVLN's context. Else the frame's
    exploration bearing ("exploration"). Grounded with G (module docstring).
    """

    def __init__(
        self,
        name: str,
        config: TaricConfig,
        perception: Perception,
        rng: np.random.Generator,
        style: StreamVLNStyleConfig | None = None,
    ) -> None:
        super().__init__(name, config, perception, rng)
        self.style = style or StreamVLNStyleConfig()
        self._window: deque[HistoryEntry] = deque(maxlen=self.style.window)
        self._evicted: list[HistoryEntry] = []
        self._memory_bearing_rad: float | None = None
        self._goal_point: NDArray[np.float64] | None = None

    def _clear(self) -> None:
        self._window.clear()
        self._evicted.clear()
        self._memory_bearing_rad = None
        self._goal_point = None

    @property
    def history(self) -> tuple[HistoryEntry, ...]:
        """The history read out: the sampled memory frames, then the window, oldest first."""
        return (*self._memory_sample(), *self._window)

    @property
    def goal_point_estimate(self) -> NDArray[np.float64] | None:
        """The triangulated goal point (x, y) of the latest frame's readout, None when the goal
        rays of the history did not give one (none, too close to parallel, or diverging)."""
        return None if self._goal_point is None else self._goal_point.copy()

    def _memory_sample(self) -> list[HistoryEntry]:
        n, m = len(self._evicted), self.style.memory_frames
        if n <= m:
            return list(self._evicted)
        return [self._evicted[i * n // m] for i in range(m)]

    def _integrate(self, cues: FrameCues) -> None:
        n_frames = len(self._evicted) + len(self._window)
        if len(self._window) == self._window.maxlen:
            self._evicted.append(self._window[0])
        origin = cues.world_from_cam[:2, 3]
        self._window.append(
            HistoryEntry(
                index=n_frames,
                x_m=float(origin[0]),
                y_m=float(origin[1]),
                yaw_rad=camera_yaw(cues.world_from_cam),
                bearing_rad=cues.cue_bearing_rad,
                goal=cues.visible,
            )
        )
        goals = [entry for entry in self.history if entry.goal]
        self._goal_point = _triangulate(goals, self.style.min_ray_spread_rad)
        if not goals:
            self._memory_bearing_rad = None
        elif self._goal_point is not None and math.hypot(*(self._goal_point - origin)) > 1e-9:
            offset = self._goal_point - origin
            self._memory_bearing_rad = math.atan2(offset[1], offset[0])
        else:
            newest = goals[-1].index
            weights = [self.style.recency_decay ** (newest - entry.index) for entry in goals]
            mean = _circular_mean([entry.bearing_rad for entry in goals], weights)
            self._memory_bearing_rad = goals[-1].bearing_rad if mean is None else mean

    def _bearing(self, cues: FrameCues) -> tuple[Mode, float]:
        if cues.goal_bearing_rad is not None:
            return "goal", cues.goal_bearing_rad
        if self._memory_bearing_rad is not None:
            return "memory", self._memory_bearing_rad
        return "exploration", cues.exploration_bearing_rad


# -- EzReal-style ---------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class EzRealStyleConfig:
    """The keyframe heading memory of ``ezreal-style``."""

    n_keyframes: int = 5
    """Headings toward the goal averaged in cue-free phases (the paper: the last 5)."""

    def __post_init__(self) -> None:
        _require_int("n_keyframes", self.n_keyframes, 1)


class EzRealStylePolicy(_BaselinePolicy):
    """Robot-centric keyframe heading memory with TARIC's modules lent (EzReal: small-object
    sensing and direction memory).

    The version of EzReal's mechanism that borrows two of TARIC's modules: the goal bearing is the
    fine focus pixel's ray (EzReal's own is one of three coarse angles, ``ezreal-native``), and
    before any keyframe the exploration cue drives (EzReal's own keeps the current heading).
    Every visible frame is a keyframe; its goal bearing is stored as a heading (a yaw in the
    odometry frame: a direction, rotated with the robot's odometry yaw, with no position). While
    the goal is visible the current goal bearing drives; in a cue-free phase the bearing is the
    circular mean of the last ``n_keyframes`` stored headings (unweighted, as EzReal's
    ``average_angles``); before any keyframe the exploration bearing drives. The memory holds a
    direction, not a place, so it goes stale when the robot detours sideways (the paper's result
    (ii)). Should the stored headings cancel out the newest one is used. Grounded with G (module
    docstring).
    """

    def __init__(
        self,
        name: str,
        config: TaricConfig,
        perception: Perception,
        rng: np.random.Generator,
        style: EzRealStyleConfig | None = None,
    ) -> None:
        super().__init__(name, config, perception, rng)
        self.style = style or EzRealStyleConfig()
        self._keyframes: deque[float] = deque(maxlen=self.style.n_keyframes)

    def _clear(self) -> None:
        self._keyframes.clear()

    @property
    def keyframe_headings_rad(self) -> tuple[float, ...]:
        """The stored headings toward the goal, oldest first (odometry-frame yaw)."""
        return tuple(self._keyframes)

    def _integrate(self, cues: FrameCues) -> None:
        if cues.goal_bearing_rad is not None:
            self._keyframes.append(cues.goal_bearing_rad)

    def _bearing(self, cues: FrameCues) -> tuple[Mode, float]:
        if cues.goal_bearing_rad is not None:
            return "goal", cues.goal_bearing_rad
        if not self._keyframes:
            return "exploration", cues.exploration_bearing_rad
        mean = _circular_mean(list(self._keyframes))
        return "memory", self._keyframes[-1] if mean is None else mean


# -- EzReal-native --------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class EzRealNativeConfig:
    """EzReal's released direction estimate and keyframe memory (``ezreal-native``)."""

    n_keyframes: int = 5
    """Keyframe headings averaged while the goal is not visible (EzReal: ``max_keyframe_compare``,
    5)."""
    column_angles: Literal["released", "pinhole"] = "released"
    """The camera-relative angle of each of the three whole-image columns. ``"released"``
    (default): EzReal's ``map_tile_to_cam_angles``, linear in the column's centre position,
    ((j + 0.5) / 3 - 0.5) * hfov to the right, i.e. +hfov/3, 0, -hfov/3 (positive left): 30 deg
    for a 90 deg camera. ``"pinhole"``: the centre ray of each column through the camera model
    (33.7 deg for a 90 deg camera), for a comparison without the released code's lens
    approximation."""

    def __post_init__(self) -> None:
        _require_int("n_keyframes", self.n_keyframes, 1)
        if self.column_angles not in ("released", "pinhole"):
            raise ValueError(
                f"column_angles must be 'released' or 'pinhole', actual value: {self.column_angles!r}"
            )


class EzRealNativePolicy(_BaselinePolicy):
    """EzReal's released mechanism (``src/tile_node.py``, ``src/utils/angle_utils.py``): three
    possible goal angles, a keyframe heading memory, straight ahead otherwise.

    EzReal scores a 2x3 / 4x6 / 8x12 tile pyramid over the *whole* image, fuses it bottom-up to the
    2x3 level and, when the goal is visible, publishes the heading of the best coarse tile: the
    robot yaw plus the angle of that tile's column, one of three angles. The shared perception
    (identical for every method, ``taric.policies.base``) scores the same pyramid inside the top-K
    exploration region instead, and no whole-image coarse tile score is asked for, so it cannot be
    read off. Project decision, the most faithful derivation that keeps the perception identical:
    the whole-image column is the one holding the shared goal cue's focus pixel o_t (the best fine
    tile under the best fused coarse tile: the strongest goal evidence found), i.e. the column
    whose coarse tiles would contain that evidence in EzReal's whole-image pyramid. It is exact
    when the region is the whole image (exploration failed, or the top-K strips are the outer
    ones), since the focus pixel then lies inside the best coarse tile itself; a focus pixel on a
    column boundary (only with ``CueConfig.focus = "coarse"``) goes to the centre column. The
    heading is the capture camera's yaw plus that column's angle (``EzRealNativeConfig``; EzReal
    adds it to the odometry yaw of the robot, whose camera looks forward).

    The visibility decision is the shared gate (EzReal's own is r > 0.85 and std > 0.05 on its
    fused coarse scores; the gate is part of the perception every method shares). Keyframes:
    EzReal stores the latest visible heading whenever its frontier planner issues a goal, which it
    does at every map update while the goal is visible (a virtual goal 0.5 m along the heading);
    without a frontier planner here, every visible frame's heading is a keyframe. Not visible:
    the unweighted circular mean of the last ``n_keyframes`` keyframe headings (EzReal's
    ``average_angles``; world yaws, rotated with odometry; the newest when they cancel out);
    before any keyframe, straight ahead of the capture camera (EzReal's hard fallback, its current
    yaw): no exploration cue. Modes: "goal", "memory", and "exploration" for straight ahead.
    Grounded with G (module docstring; EzReal's frontier planner plans on an occupancy map).
    """

    def __init__(
        self,
        name: str,
        config: TaricConfig,
        perception: Perception,
        rng: np.random.Generator,
        style: EzRealNativeConfig | None = None,
    ) -> None:
        super().__init__(name, config, perception, rng)
        self.style = style or EzRealNativeConfig()
        self._keyframes: deque[float] = deque(maxlen=self.style.n_keyframes)
        self._goal_heading_rad: float | None = None

    def _clear(self) -> None:
        self._keyframes.clear()
        self._goal_heading_rad = None

    @property
    def keyframe_headings_rad(self) -> tuple[float, ...]:
        """The stored keyframe headings, oldest first (odometry-frame yaw)."""
        return tuple(self._keyframes)

    def image_column(self, focus_px: NDArray[np.float64]) -> int:
        """The whole-image 2x3 column (0 left, 1 centre, 2 right) holding a pixel (class
        docstring; a pixel on a column boundary goes to the centre column)."""
        camera = self.camera
        if camera is None:
            raise RuntimeError("the camera is known after the first perceive()")
        position = 3.0 * float(focus_px[0]) / camera.width
        nearest = round(position)
        if nearest in (1, 2) and abs(position - nearest) < 1e-9:
            return 1
        return min(max(math.floor(position), 0), 2)

    def column_angle_rad(self, column: int) -> float:
        """Camera-relative angle (positive left) of a whole-image column (``column_angles``)."""
        camera = self.camera
        if camera is None:
            raise RuntimeError("the camera is known after the first perceive()")
        if self.style.column_angles == "released":
            return (0.5 - (column + 0.5) / 3.0) * self._hfov_rad
        return math.atan2(camera.cx - (column + 0.5) * camera.width / 3.0, camera.fx)

    def _integrate(self, cues: FrameCues) -> None:
        self._goal_heading_rad = None
        if cues.focus_px is None:
            return
        angle = self.column_angle_rad(self.image_column(cues.focus_px))
        self._goal_heading_rad = float(wrap_angle(camera_yaw(cues.world_from_cam) + angle))
        self._keyframes.append(self._goal_heading_rad)

    def _bearing(self, cues: FrameCues) -> tuple[Mode, float]:
        if self._goal_heading_rad is not None:
            return "goal", self._goal_heading_rad
        if not self._keyframes:
            return "exploration", camera_yaw(cues.world_from_cam)
        mean = _circular_mean(list(self._keyframes))
        return "memory", self._keyframes[-1] if mean is None else mean


# -- GPT-4o+GeNIE-style ---------------------------------------------------------------------------


def sector_branches(traversable: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """The runs of contiguous traversable sectors as (first, stop) index ranges, left to right
    (sector 0 is the leftmost)."""
    mask = np.asarray(traversable, dtype=bool).ravel()
    padded = np.concatenate(([False], mask, [False])).astype(np.int8)
    changes = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b)) for a, b in zip(changes[::2], changes[1::2], strict=True)]


class GenieStylePolicy(_BaselinePolicy):
    """Goal localisation passed to a branch-choosing traversability planner (GPT-4o+GeNIE).

    The paper's pairing: the goal is localised in each RGB frame, the pixel back-projected to a
    goal bearing and passed to GeNIE's traversability-aware planner. Here the goal localisation is
    the shared goal cue (so it is as good as TARIC's); when the gate fails the bearing is the
    frame's exploration bearing (project decision: the same fallback every frame-wise method gets,
    rather than an unstable top-tile guess).

    The chooser follows GeNIE's ``plan_on_bev``, which drops the paths over costly cells,
    clusters the rest, takes the cluster closest to the goal direction and averages its cheapest
    paths. On the sector profile: the branches are the runs of contiguous traversable sectors
    (``sector_branches``: directions between which the robot can sweep without crossing a blocked
    one, the clusters of feasible paths); the chosen branch is the one whose angular span (from
    its leftmost sector's left edge to its rightmost sector's right edge) is closest to the bearing
    (distance 0 when the bearing's own sector is in it; ties: the branch with a sector nearer
    straight ahead, then the leftmost). Feasibility stays reject-only: when the bearing's own
    sector is traversable, its branch is chosen and the bearing itself is driven. Project
    decision: GeNIE would drive the average of the cluster's cheapest paths, but its clusters are
    narrow (at most four over the path fan, merged within 40 deg) while a branch here may span the
    whole field of view, so its safest sector can be 45 deg off a goal straight ahead in open
    ground, a detour GeNIE does not make; and the shared grounding ends a detour only when a
    bearing is driven as it is. When the own sector is blocked (or the bearing is out of view in a
    detour), the robot takes the *safest* sector of the chosen branch, the highest risk-adjusted
    score mu - lambda sigma (ties: the sector nearer the bearing, then nearer straight ahead):
    GeNIE's cheapest paths of the nearest cluster, neither the traversable sector closest to the
    bearing (TARIC's G) nor the safest one anywhere. Nothing traversable: the shared turn in
    place. This is the "safe-but-not-goal-consistent" detour of result (iii).
    """

    def _bearing(self, cues: FrameCues) -> tuple[Mode, float]:
        return ("goal" if cues.visible else "exploration"), cues.cue_bearing_rad

    def _select(self, rel_rad: float, traversable: NDArray[np.bool_]) -> float | None:
        n = len(self._centers_rad)
        own = sector_index(rel_rad, self._hfov_rad, n)
        if own is not None and traversable[own]:
            return rel_rad
        branches = sector_branches(traversable)
        if not branches:
            return None
        width = self._hfov_rad / n
        centers = self._centers_rad

        def distance(branch: tuple[int, int]) -> tuple[float, float, int]:
            first, stop = branch
            left, right = self._hfov_rad / 2.0 - first * width, self._hfov_rad / 2.0 - stop * width
            gap = 0.0 if right <= rel_rad <= left else min(abs(rel_rad - left), abs(rel_rad - right))
            return gap, float(np.abs(centers[first:stop]).min()), first

        first, stop = min(branches, key=distance)
        assert self._profile is not None
        safety = self._profile.mean - self.config.traversability.lam * self._profile.std
        best = min(
            range(first, stop),
            key=lambda i: (-safety[i], abs(centers[i] - rel_rad), abs(centers[i]), i),
        )
        return float(centers[best])


# -- NoMaD-style ----------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class NoMaDStyleConfig:
    """When ``nomad-style`` counts the goal as visible nearby."""

    near_tile_score: float = 0.5
    """A fine (8x12) goal tile with a raw score at least this shows the goal."""
    near_min_tiles: int = 2
    """The goal is near when it passes the gate and shows on at least this many fine tiles.
    Project decision: the perception gives no range, so nearness is the goal's apparent size. A
    fine tile is 1/12 of the goal region (about 27 px over the two-strip region of a 640 px,
    90 deg image, focal 320 px), and a tile needs about 5 goal pixels to score 0.5 in the
    simulator's perception; a 3 m object (960 / d px wide at d m) fills two tiles reliably from
    about 35 m and sometimes from farther when it straddles a tile edge: the short range at which
    an image-goal policy like NoMaD recognises and homes on its goal."""

    def __post_init__(self) -> None:
        if not 0.0 < self.near_tile_score <= 1.0:
            raise ValueError(f"near_tile_score must be in (0, 1], actual value: {self.near_tile_score}")
        _require_int("near_min_tiles", self.near_min_tiles, 1)


class NoMaDStylePolicy(_BaselinePolicy):
    """Undirected exploration with collision avoidance, homing when the goal is visible nearby,
    with TARIC's modules lent (NoMaD: goal-masked diffusion policy; its undirected mode explores,
    its goal mode homes on a goal image).

    The version of NoMaD's mechanism that borrows two things NoMaD does not have: a held
    exploratory heading (NoMaD samples new paths at every call, ``nomad-native``) and recognition
    of the *text* goal through the shared goal cue (NoMaD's goal is an image, and it cannot read
    an instruction).

    Exploration: the robot keeps an exploratory heading (odometry yaw) while its sector in the
    current view is traversable; when it is blocked or out of view, a new one is drawn uniformly
    among the traversable sectors of the frame, one ``rng.integers(n_traversable)`` draw (sector
    index order), and the heading is that sector's centre. Persistence makes the exploration
    cover ground instead of dithering. With no sector traversable the old heading stays (first
    frame: straight ahead) and the shared turn in place looks for a way. The instruction's
    exploration phrase is not used: the exploration is undirected. Homing: when the goal passes
    the gate and is near (``NoMaDStyleConfig``), the goal bearing is grounded with G, and the
    exploratory heading continues from it when the goal is lost again.
    """

    def __init__(
        self,
        name: str,
        config: TaricConfig,
        perception: Perception,
        rng: np.random.Generator,
        style: NoMaDStyleConfig | None = None,
    ) -> None:
        super().__init__(name, config, perception, rng)
        self.style = style or NoMaDStyleConfig()
        self._explore_yaw_rad: float | None = None
        self._homing = False

    def _clear(self) -> None:
        self._explore_yaw_rad = None
        self._homing = False

    @property
    def exploration_heading_rad(self) -> float | None:
        """The current exploratory heading (odometry yaw), None before the first frame."""
        return self._explore_yaw_rad

    def goal_near(self, cues: FrameCues) -> bool:
        """Whether the frame shows the goal nearby (gate passed and large enough)."""
        if not cues.visible or cues.fine_scores is None:
            return False
        return (
            int(np.count_nonzero(cues.fine_scores >= self.style.near_tile_score)) >= self.style.near_min_tiles
        )

    def _integrate(self, cues: FrameCues) -> None:
        assert self._profile is not None
        self._homing = self.goal_near(cues)
        if self._homing:
            self._explore_yaw_rad = cues.goal_bearing_rad
            return
        cam_yaw = camera_yaw(cues.world_from_cam)
        traversable = self._profile.traversable_mask()
        if self._explore_yaw_rad is not None:
            rel = relative_to_camera(self._explore_yaw_rad, cues.world_from_cam)
            own = sector_index(rel, self._hfov_rad, len(self._centers_rad))
            if own is not None and traversable[own]:
                return
        candidates = np.flatnonzero(traversable)
        if candidates.size:
            choice = int(candidates[int(self.rng.integers(candidates.size))])
            self._explore_yaw_rad = float(wrap_angle(cam_yaw + self._centers_rad[choice]))
        elif self._explore_yaw_rad is None:
            self._explore_yaw_rad = cam_yaw

    def _bearing(self, cues: FrameCues) -> tuple[Mode, float]:
        assert self._explore_yaw_rad is not None
        if self._homing and cues.goal_bearing_rad is not None:
            return "goal", cues.goal_bearing_rad
        return "exploration", self._explore_yaw_rad


# -- NoMaD-native ---------------------------------------------------------------------------------


class NoMaDNativePolicy(_BaselinePolicy):
    """NoMaD's released exploration (``deployment/src/explore.py``): new paths sampled at every
    call, no held heading, no text goal.

    NoMaD's exploration loop masks the goal, draws 8 action sequences from its diffusion policy
    with fresh noise at every call, conditioned on the recent frames, and executes a waypoint of
    the first one; nothing is carried from one call to the next but the frames, and an instruction
    cannot be read (its goal mode takes a goal *image*). The stand-in: at every integrated
    perception update a fresh heading, drawn uniformly among the traversable sectors of the frame
    (one ``rng.integers(n_traversable)`` draw from the policy's ``rng``, sector index order; the
    heading is that sector's centre, an odometry yaw fixed at the frame), the learned collision
    avoidance of its samples; no persistence; the goal cue is never used, even when it is visible
    (mode always "exploration"), and it never stops itself. With no sector traversable no draw is
    made and the heading is straight ahead of the capture camera (the shared turn in place then
    applies). Project decision: uniform over the feasible sectors because the diffusion samples
    of an undirected policy are spread over the feasible paths, with no preferred one.
    """

    def __init__(
        self, name: str, config: TaricConfig, perception: Perception, rng: np.random.Generator
    ) -> None:
        super().__init__(name, config, perception, rng)
        self._heading_rad: float | None = None

    def _clear(self) -> None:
        self._heading_rad = None

    @property
    def exploration_heading_rad(self) -> float | None:
        """The latest frame's exploratory heading (odometry yaw), None before the first frame."""
        return self._heading_rad

    def _integrate(self, cues: FrameCues) -> None:
        assert self._profile is not None
        cam_yaw = camera_yaw(cues.world_from_cam)
        candidates = np.flatnonzero(self._profile.traversable_mask())
        if candidates.size:
            choice = int(candidates[int(self.rng.integers(candidates.size))])
            self._heading_rad = float(wrap_angle(cam_yaw + self._centers_rad[choice]))
        else:
            self._heading_rad = cam_yaw

    def _bearing(self, cues: FrameCues) -> tuple[Mode, float]:
        assert self._heading_rad is not None
        return "exploration", self._heading_rad

    def arrived(self, cues: FrameCues, world_from_base: NDArray[np.float64]) -> bool:
        """Never: with no text goal there is nothing to judge arrival by (module docstring)."""
        return False
