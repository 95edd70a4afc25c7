"""The paper's baselines as *-style mechanism re-implementations on TARIC's own perception.

These are **not** the original models (NoMaD, NaviLLM, StreamVLN, GPT-4o+GeNie, EzReal): none of
their networks or code runs here. Each class reproduces the *guidance mechanism* the paper
attributes to its namesake (paper Sec. II and IV-A, results (i)-(iii)) on the very same perception
results as TARIC (``TaricNavigator.perceive``: exploration tiles, the EzReal goal pyramid inside the
top-K exploration region, N sector scores), so that a comparison measures the mechanism, not the
model behind it:

* ``navillm-style`` (:class:`NaviLLMStylePolicy`): frame-wise re-grounding, no memory;
* ``streamvln-style`` (:class:`StreamVLNStylePolicy`): implicit history, a decaying robot-centric
  heading history;
* ``ezreal-style`` (:class:`EzRealStylePolicy`): robot-centric keyframe heading memory, the
  average of the last 5 headings toward the goal;
* ``genie-style`` (:class:`GenieStylePolicy`): goal localisation with reject-only traversability
  that falls back to the safest local direction;
* ``nomad-style`` (:class:`NoMaDStylePolicy`): undirected exploration with collision avoidance,
  homing on the goal only when it is visible nearby.

Decisions shared by every baseline (the paper does not describe them; each is chosen so that no
baseline is weaker than a fair, sensible version of its mechanism):

* **Cues.** The goal bearing is the navigator's: the goal pyramid fused and gated by the
  visibility test (tau_vis), the focus pixel back-projected. The exploration bearing is the
  navigator's too: the centre ray of the top exploration tile, straight ahead when that call
  failed. A perception failure degrades a baseline exactly as it degrades TARIC, and is counted
  in ``stats`` the same way.
* **Traversability.** Every baseline reads the same sector profile as TARIC (EMA mean, recent
  std, mu - lambda sigma >= tau_trav, restarted when the camera turns past ``reset_yaw_rad``).
  The originals avoid obstacles through learned actions or a planner; without any feasibility
  check a baseline would simply drive into the first lake and be taken over, which measures
  nothing about its guidance. So the re-grounding and memory baselines (navillm, streamvln,
  ezreal) and NoMaD-style's goal homing ground their bearing with TARIC's own operator G (keep a
  traversable bearing, else snap to the closest traversable sector); only GeNie-style uses
  reject-only feasibility, because that is the mechanism the paper attributes to it, and
  NoMaD-style's exploration picks among traversable sectors, its own collision avoidance. The
  comparison thus isolates the bearing source and its memory, which is what the paper's claims
  (i) and (ii) are about, and claim (iii) through GeNie-style.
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
  (never two in a row).
* **Randomness** only from the policy's ``rng`` (NoMaD-style's exploratory headings); the others
  are deterministic functions of their perception results.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from taric.config import TaricConfig
from taric.geometry import PinholeCamera, camera_yaw, check_pose, relative_to_camera, wrap_angle, yaw_of
from taric.navigator import NavigatorStats, StaleViewFilter
from taric.perception.base import Perception
from taric.policies.base import Policy, PolicyStats
from taric.reading import FrameCues, PerceptionResult, grounded_guidance, read_cues
from taric.traversability import (
    DetourGrounding,
    TraversabilityProfile,
    ground_bearing,
    sector_centers_rad,
    sector_index,
)
from taric.types import Guidance, Mode

__all__ = [
    "EzRealStyleConfig",
    "EzRealStylePolicy",
    "FrameCues",
    "GenieStylePolicy",
    "NaviLLMStylePolicy",
    "NoMaDStyleConfig",
    "NoMaDStylePolicy",
    "StreamVLNStyleConfig",
    "StreamVLNStylePolicy",
]


class _BaselinePolicy(Policy):
    """Shared machinery: cue reading, the sector profile, grounding, stats (module docstring).

    A subclass implements ``_integrate(cues)`` (its memory update) and ``_bearing(cues)`` ->
    (mode, world-yaw bearing), and may replace ``_select`` (the grounding rule).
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
        return grounded_guidance(cues, mode, bearing, (heading, turn, target), self._profile, traversable)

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
        return read_cues(result, result.obs.camera, self.config.cues)

    def _ground(
        self, bearing_rad: float, traversable: NDArray[np.bool_], world_from_cam: NDArray[np.float64]
    ) -> tuple[float | None, bool, float | None]:
        """(heading, turn_in_place, turn_target) with the navigator's semantics (module docstring)."""
        assert self._grounding is not None
        return self._grounding.ground(bearing_rad, world_from_cam, lambda rel: self._select(rel, traversable))


def _unit(yaw_rad: float) -> NDArray[np.float64]:
    return np.array([math.cos(yaw_rad), math.sin(yaw_rad)])


# -- NaviLLM-style --------------------------------------------------------------------------------


class NaviLLMStylePolicy(_BaselinePolicy):
    """Frame-wise re-grounding, no memory (NaviLLM: frame-wise VLM direction prediction).

    Each frame is independent: the goal bearing when the goal cue passes the gate, else the
    exploration bearing of the same frame; nothing of earlier frames is kept (beyond the shared
    sector profile). Grounded with G (module docstring). When the cue vanishes the bearing jumps
    to whatever the current frame's exploration cue says: the heading flips and drift of the
    paper's result (i).
    """

    def _bearing(self, cues: FrameCues) -> tuple[Mode, float]:
        return ("goal" if cues.visible else "exploration"), cues.cue_bearing_rad


# -- StreamVLN-style -------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class StreamVLNStyleConfig:
    """The implicit history of ``streamvln-style``."""

    history_decay: float = 0.8
    """Weight the history keeps at each perception update; the new frame's bearing gets
    1 - history_decay. Project decision: 0.8 gives a half-life of ln 0.5 / ln 0.8 = 3.1 updates
    (about 9 s at the paper's 2.8 s per update), a short context like a sliding window of recent
    frames, long enough to carry a goal direction across a brief occlusion."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.history_decay < 1.0:
            raise ValueError(f"history_decay must be in [0, 1), actual value: {self.history_decay}")


class StreamVLNStylePolicy(_BaselinePolicy):
    """Implicit history: a decaying robot-centric heading history (StreamVLN: sequence model with
    implicit memory).

    Every frame's own bearing (goal when visible, else exploration) enters the history as a unit
    vector in the robot frame of its capture, u_t = (cos a_t, sin a_t) with a_t = bearing - base
    yaw; h_t = decay h_(t-1) + (1 - decay) u_t (h = u on the first frame). The readout is the
    world bearing base yaw_t + atan2(h_t), with base yaw_t the capture yaw of the latest frame.
    The history is egocentric and never compensated for the robot's own rotation or translation,
    as an implicit context has no odometry: after the robot turns towards a remembered "20 deg
    left", the entry still says "20 deg left" of the new heading and pulls further (overshoot),
    and exploration bearings of cue-free frames blur the goal direction (the paper's result (ii)).
    Should the history cancel out (|h| < 1e-9) the frame's own bearing is used. Mode: "goal" on a
    visible frame, "memory" while the history holds a goal observation, else "exploration".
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
        self._history: NDArray[np.float64] | None = None
        self._goal_seen = False

    def _clear(self) -> None:
        self._history = None
        self._goal_seen = False

    @property
    def history_in_base(self) -> NDArray[np.float64] | None:
        """h, the decayed history vector in the robot frame (None before the first frame)."""
        return None if self._history is None else self._history.copy()

    def _integrate(self, cues: FrameCues) -> None:
        entry = _unit(cues.cue_bearing_rad - yaw_of(cues.world_from_base))
        decay = self.style.history_decay
        self._history = entry if self._history is None else decay * self._history + (1.0 - decay) * entry
        self._goal_seen |= cues.visible

    def _bearing(self, cues: FrameCues) -> tuple[Mode, float]:
        mode: Mode = "goal" if cues.visible else ("memory" if self._goal_seen else "exploration")
        h = self._history
        if h is None or math.hypot(h[0], h[1]) < 1e-9:
            return mode, cues.cue_bearing_rad
        return mode, float(wrap_angle(yaw_of(cues.world_from_base) + math.atan2(h[1], h[0])))


# -- EzReal-style ---------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class EzRealStyleConfig:
    """The keyframe heading memory of ``ezreal-style``."""

    n_keyframes: int = 5
    """Headings toward the goal averaged in cue-free phases (the paper: the last 5)."""

    def __post_init__(self) -> None:
        if (
            not isinstance(self.n_keyframes, int)
            or isinstance(self.n_keyframes, bool)
            or self.n_keyframes < 1
        ):
            raise ValueError(f"n_keyframes must be an int >= 1, actual value: {self.n_keyframes!r}")


class EzRealStylePolicy(_BaselinePolicy):
    """Robot-centric keyframe heading memory (EzReal: small-object sensing and direction memory).

    Every visible frame is a keyframe; its goal bearing is stored as a heading (a yaw in the
    odometry frame: a direction, rotated with the robot's odometry yaw, with no position). While
    the goal is visible the current goal bearing drives; in a cue-free phase the bearing is the
    circular mean of the last ``n_keyframes`` stored headings (unweighted: the paper's "average";
    EzReal itself weights by saliency, which the paper does not ask for); before any keyframe the
    exploration bearing drives. The memory holds a direction, not a place, so it goes stale when
    the robot detours sideways (the paper's result (ii)). Should the stored headings cancel out
    the newest one is used. Grounded with G (module docstring).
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
        vectors = np.array([_unit(yaw) for yaw in self._keyframes]).sum(axis=0)
        if math.hypot(vectors[0], vectors[1]) < 1e-9:
            return "memory", self._keyframes[-1]
        return "memory", math.atan2(vectors[1], vectors[0])


# -- GPT-4o+GeNie-style ---------------------------------------------------------------------------


class GenieStylePolicy(_BaselinePolicy):
    """Goal localisation with reject-only traversability (GPT-4o+GeNie).

    The paper's pairing: the goal is localised in each RGB frame, the pixel back-projected to a
    goal bearing and passed unchanged to GeNie's traversability-aware planner. Here the goal
    localisation is the shared goal cue (so it is as good as TARIC's); when the gate fails the
    bearing is the frame's exploration bearing (project decision: the same fallback every
    frame-wise method gets, rather than an unstable top-tile guess). Feasibility is reject-only:
    a bearing whose own sector is traversable is driven as it is; otherwise it is vetoed and the
    robot takes the *safest* local direction, the traversable sector with the highest
    risk-adjusted score mu - lambda sigma (ties: the sector nearer straight ahead), never the
    traversable sector closest to the bearing (that is TARIC's G). Nothing traversable: the
    shared turn in place. This is the "safe-but-not-goal-consistent" detour of result (iii).
    """

    def _bearing(self, cues: FrameCues) -> tuple[Mode, float]:
        return ("goal" if cues.visible else "exploration"), cues.cue_bearing_rad

    def _select(self, rel_rad: float, traversable: NDArray[np.bool_]) -> float | None:
        own = sector_index(rel_rad, self._hfov_rad, len(self._centers_rad))
        if own is not None and traversable[own]:
            return rel_rad
        if not traversable.any():
            return None
        assert self._profile is not None
        trav = self.config.traversability
        safety = self._profile.mean - trav.lam * self._profile.std
        order = np.lexsort((np.abs(self._centers_rad), -safety))
        best = next(int(i) for i in order if traversable[i])
        return float(self._centers_rad[best])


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
        if not isinstance(self.near_min_tiles, int) or self.near_min_tiles < 1:
            raise ValueError(f"near_min_tiles must be an int >= 1, actual value: {self.near_min_tiles!r}")


class NoMaDStylePolicy(_BaselinePolicy):
    """Undirected exploration with collision avoidance, homing when the goal is visible nearby
    (NoMaD: goal-masked diffusion policy; its undirected mode explores, its goal mode homes on a
    goal it recognises).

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
