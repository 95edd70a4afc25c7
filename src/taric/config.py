"""Frozen, keyword-only configs whose defaults are the paper's values.

Every hyperparameter default is the paper's Table "Hyperparameter settings" unless the field's
comment says it is a project decision (the paper leaves it open) or a project extension.
Platform profiles are named presets: ``TaricConfig.for_platform("scout_mini" | "go1")``.
The ablation switches of the paper's Table (ablations) live here too, so that one navigator runs
the full system and every variant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Literal, TypedDict

__all__ = [
    "ADDITIONS",
    "CONSISTENCY_RAD",
    "DRIFT_SCALE_ERROR",
    "DRIFT_YAW_RW_RAD_PER_SQRT_M",
    "EVIDENCE_FLOOR",
    "PLATFORM_TAU_TRAV",
    "CueConfig",
    "GateConfig",
    "MemoryConfig",
    "NearFieldConfig",
    "ProgressConfig",
    "StopConfig",
    "TaricConfig",
    "TraversabilityConfig",
]

#: Traversability threshold per platform profile (paper, Sec. III-A.3).
ADDITIONS = ("evidence_floor", "consistency", "near_field", "progress", "drift_aware")
"""TARIC's additions beyond the paper (issue "TARIC beyond the paper"), each a switch: ``GateConfig``'s
evidence floor and temporal consistency, ``NearFieldConfig``, ``ProgressConfig``, the drift-aware memory
(``MemoryConfig.drift_yaw_rw_rad_per_sqrt_m``, ``drift_scale_error``). ``TaricConfig.ablation`` takes
``"paper_plus_<addition>"``: the paper's method (``"paper_bootstrap"``) with that addition alone."""

ABLATIONS = (
    "full",
    "no_cue_extraction",
    "2d_memory",
    "no_grounding",
    "paper_bootstrap",
    "paper_literal",
    *(f"{prefix}_plus_{name}" for prefix in ("paper", "full") for name in ADDITIONS),
    "paper_plus_all",
    "all_additions",
    "no_additions",
)
"""The names ``TaricConfig.ablation`` takes."""

PLATFORM_TAU_TRAV: dict[str, float] = {"scout_mini": 0.7, "go1": 0.5}


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


def _require_count(config: object, name: str, minimum: int) -> None:
    """ValueError unless the field is an int (not a bool) >= ``minimum``."""
    value = getattr(config, name)
    _require(
        isinstance(value, int) and not isinstance(value, bool) and value >= minimum,
        f"{name} must be an int >= {minimum}, actual value: {value!r}",
    )


def _check_grid(name: str, grid: tuple[int, int]) -> None:
    _require(
        len(grid) == 2 and all(isinstance(n, int) and n >= 1 for n in grid),
        f"{name} must be (rows, cols) of positive ints, actual value: {grid!r}",
    )


@dataclass(frozen=True, kw_only=True)
class CueConfig:
    """Exploration cue, goal pyramid and visibility gate (paper Sec. III-A.1, III-A.2)."""

    top_k: int = 2
    """K: exploration tiles kept; goal extraction runs inside the box that covers them."""
    exploration_grid: tuple[int, int] = (1, 4)
    """(rows, cols) exploration partition. Project decision: four full-height vertical strips,
    each a quarter of the image width, because the exploration cue is a *direction* and a strip
    holds everything seen in that direction (near path and far landmark alike)."""
    tau_vis: float = 1.5
    """Visibility gate: visible iff max(s) / (mean(s) + eps) > tau_vis on the fused coarse level."""
    eps: float = 1e-6
    """The epsilon of the peakedness ratio."""
    focus: Literal["coarse", "fine"] = "fine"
    """Goal focus pixel o_t. ``"coarse"`` (the paper's literal text): centre of the top coarse
    tile. ``"fine"`` (default, project decision): descend from the top coarse tile to its best
    fused mid child, then to that cell's best fine child, and take the fine tile's centre. The
    coarse centre quantises o_t to a third of the goal region (about 107 px, 19 deg, in a 640 px
    image), an error many times the paper's own sigma_obs = 15 px and one that makes two rays
    to the same goal parallel on a straight approach; a fine tile (about 27 x 60 px) matches
    sigma_obs. The top coarse tile, and so the gate, is the same for both."""
    exploration_cue: bool = True
    """Ablation "w/o Cue Extraction" when False: no exploration tiles, the goal pyramid covers the
    whole image, and when the gate fails the bearing is the unstable top-tile goal guess instead
    of an exploration bearing (no exploration fallback)."""
    stale_view_rad: float | None = math.radians(45.0)
    """Project decision (the paper is silent): a frame without a visible goal, captured facing
    more than this from the heading the robot was last commanded, is a *stale view*: it does not
    replace the latest guidance state (exploration bearing, sector profile, grounding frame), so
    the robot keeps executing its command until a frame taken facing it arrives (never two frames
    in a row are ignored, so a robot whose controller does not follow the heading still gets
    every other frame). Why: with a model
    as slow as its period (2.8 s), each frame is captured at the instant the previous result is
    applied, before the robot acts on it, so results alternate between two chains of views, each
    grounded in its own frame; once the chains face opposite ways along a path (after a search
    turn, say) the robot turns back and forth every update, for ever. None: every frame replaces
    the state (the paper's literal text)."""

    def __post_init__(self) -> None:
        _check_grid("exploration_grid", self.exploration_grid)
        _require(
            self.stale_view_rad is None or 0.0 < self.stale_view_rad <= math.pi,
            f"stale_view_rad must be None or in (0, pi], actual value: {self.stale_view_rad}",
        )
        n_tiles = self.exploration_grid[0] * self.exploration_grid[1]
        _require(
            1 <= self.top_k <= n_tiles,
            f"top_k must be in [1, {n_tiles}] for exploration_grid {self.exploration_grid}, "
            f"actual value: {self.top_k}",
        )
        _require(self.tau_vis > 0, f"tau_vis must be > 0, actual value: {self.tau_vis}")
        _require(self.eps > 0, f"eps must be > 0, actual value: {self.eps}")
        _require(
            self.focus in ("coarse", "fine"),
            f"focus must be 'coarse' or 'fine', actual value: {self.focus!r}",
        )


@dataclass(frozen=True, kw_only=True)
class TraversabilityConfig:
    """Sector traversability profile and grounding operator G (paper Sec. III-A.3)."""

    n_sectors: int = 10
    """N heading sectors over the horizontal field of view."""
    beta: float = 0.5
    """EMA factor: mu_i <- (1 - beta) mu_i + beta s_i."""
    lam: float = 1.0
    """Risk sensitivity lambda: sector i is traversable iff mu_i - lam sigma_i >= tau_trav."""
    tau_trav: float = 0.7
    """Traversability threshold; 0.7 wheeled (Scout Mini), 0.5 legged (Go1)."""
    std_window: int = 5
    """Project decision: sigma_i is the population std of the last ``std_window`` raw scores of
    sector i (the paper says "recent scores"). Five updates at 0.3-0.5 Hz span 10-17 s."""
    reset_yaw_rad: float | None = None
    """Project decision: a sector's history describes one direction only while the camera keeps
    it; once the camera has turned more than this from the yaw where the history began, the
    profile restarts (also on a step whose sector scores failed). ``None`` means one sector
    width (hfov / N)."""
    grounding: bool = True
    """Ablation "w/o Trav. Grounding" when False: semantic bearings are used directly as headings."""

    def __post_init__(self) -> None:
        _require_count(self, "n_sectors", 1)
        _require(0.0 < self.beta <= 1.0, f"beta must be in (0, 1], actual value: {self.beta}")
        _require(self.lam >= 0.0, f"lam must be >= 0, actual value: {self.lam}")
        _require(0.0 <= self.tau_trav <= 1.0, f"tau_trav must be in [0, 1], actual value: {self.tau_trav}")
        _require_count(self, "std_window", 1)
        _require(
            self.reset_yaw_rad is None or self.reset_yaw_rad > 0,
            f"reset_yaw_rad must be None or > 0, actual value: {self.reset_yaw_rad}",
        )


DRIFT_YAW_RW_RAD_PER_SQRT_M = 0.002
DRIFT_SCALE_ERROR = 0.01
"""The drift-aware memory's odometry error model: the benchmark's drift setting
(``taric.sim.robot.DriftConfig.typical()``; a robot would take its own odometry's figures)."""

EVIDENCE_FLOOR = 0.5
"""``GateConfig.evidence_floor`` of the addition: the raw tile score at which a tile holds a few goal
pixels in the simulator's perception (``StopConfig.tile_score``, a model's "probably there")."""
CONSISTENCY_RAD = math.radians(10.0)
"""``GateConfig.consistency_rad`` of the addition: twice the bearing of a fine tile's half width
(a fine tile is 1/12 of the goal region, at most 7.5 deg of a 90 deg view) plus the bearing change
of 2 m of driving past a goal 50 m off."""


@dataclass(frozen=True, kw_only=True)
class GateConfig:
    """Gate precision (project extension beyond the paper; ``TaricNavigator.update``).

    The paper's gate is relative only (the fused coarse level's peakedness above ``tau_vis``): it
    opens whenever one tile stands out, also when all it holds is a weak response to something that
    shares a word with the goal, and every opening steers the robot and feeds the memory. Two tests
    are added on top of it, for TARIC only (the baselines keep the paper's gate):"""

    evidence_floor: float | None = EVIDENCE_FLOOR
    """An absolute floor: a cue passes only if the model scored the fine tile at its focus pixel at
    least this (raw score). None: the paper's relative gate alone (``taric-paper``). On by default
    (``EVIDENCE_FLOOR``), the one addition that helped on the project's reduced protocol (seed 0,
    30 episodes per scene): on top of the project's memory, Wild SR 10.0 -> 26.7 % and the gate's
    precision 39.7 -> 57.0 %; on top of the paper's method, precision 3.1 -> 20.7 % (SR 0 both
    ways). README, "Beyond the paper"."""
    consistency_rad: float | None = None
    """Temporal consistency: a visible cue may bootstrap or re-weight the memory only when the
    previous step's cue was visible too and its goal bearing agrees with this one in the world
    frame within this angle (it still steers the robot in goal mode). None (the default): every
    visible cue feeds the memory (the paper). The addition's value is ``CONSISTENCY_RAD``; off by
    default: on the project's reduced protocol it raised the gate's precision (3.1 -> 20.3 % on
    the paper's method, 39.7 -> 48.9 % on the project's) but not SR beyond one episode in 30
    (README, "Beyond the paper")."""

    def __post_init__(self) -> None:
        _require(
            self.evidence_floor is None or 0.0 < self.evidence_floor <= 1.0,
            f"evidence_floor must be None or in (0, 1], actual value: {self.evidence_floor}",
        )
        _require(
            self.consistency_rad is None or 0.0 < self.consistency_rad <= math.pi,
            f"consistency_rad must be None or in (0, pi], actual value: {self.consistency_rad}",
        )


@dataclass(frozen=True, kw_only=True)
class ProgressConfig:
    """Instruction progress (project extension beyond the paper; ``taric.progress``).

    The paper scores the whole exploration phrase in every frame, so a landmark the robot has
    already passed attracts the exploration cue as much as the next one. With progress, the phrase
    is split into its ordered clauses, the exploration tiles score the current clause, its landmark
    is kept in a world-aligned particle memory (``ParticleCueMemory``, the goal's machinery), and
    the clause advances once that belief falls behind the robot."""

    enabled: bool = False
    """True: score the current clause (methods ``taric-paper+progress``, ``taric+progress``). Off by
    default: on the project's reduced protocol it raised CFSR@50 in both scenes (Suburban 26.7 ->
    46.7 % on the project's memory) but SR by 2 episodes in 30 on the project's memory and none on
    the paper's, with more takeovers (README, "Beyond the paper")."""
    landmark_score: float = 0.5
    """The current clause's landmark is in view when its best exploration strip scores at least
    this (the simulated model's response to a named landmark of a few tens of pixels); that strip's
    centre, at the horizon, is then an observation of the landmark."""
    sigma_obs_px: float = 46.0
    """The landmark memory's reprojection std, pixels of a 640 px image: an exploration strip is a
    quarter of the image wide (160 px), and a uniform position over it has std 160 / sqrt(12)."""
    passed_rad: float = math.radians(100.0)
    """A landmark is passed once its belief's bearing from the robot lies more than this from the
    robot's heading: behind the robot's side (90 deg), with 10 deg for the belief's noise."""

    unseen_steps: int = 3
    """... and once the landmark has not been in view for this many consecutive steps: a landmark
    the robot passes leaves the field of view, while a belief triangulated from a few strip-wide
    rays can swing behind the robot while the landmark is still ahead (on the project's Wild
    episodes 0-5 of seed 0, the belief alone passed all four landmarks within 100 m of driving)."""

    def __post_init__(self) -> None:
        _require(isinstance(self.enabled, bool), f"enabled must be a bool, actual value: {self.enabled!r}")
        _require(
            0.0 < self.landmark_score <= 1.0,
            f"landmark_score must be in (0, 1], actual value: {self.landmark_score}",
        )
        _require(
            math.isfinite(self.sigma_obs_px) and self.sigma_obs_px > 0.0,
            f"sigma_obs_px must be finite and > 0, actual value: {self.sigma_obs_px}",
        )
        _require_count(self, "unseen_steps", 0)
        _require(
            math.pi / 2.0 <= self.passed_rad <= math.pi,
            f"passed_rad must be in [pi/2, pi], actual value: {self.passed_rad}",
        )


@dataclass(frozen=True, kw_only=True)
class NearFieldConfig:
    """Latency-proof grounding (project extension beyond the paper; ``taric.nearfield``).

    The paper grounds a bearing in the sector scores of a frame that is 2.8-5.6 s old when the robot
    acts on it (its failure mode 4), so a barrier the frame saw 3 m ahead may already be under the
    robot. The near-field map keeps each frame's sector verdicts on the ground they describe, in the
    world frame at the frame's capture pose, and the guidance layer reads them along the heading
    from the robot's *current* pose: a heading is executed only as far as recent views have seen
    its ground clear (``Guidance.clearance_m``, which the control layer honours)."""

    enabled: bool = False
    """True: the near-field check (method ``taric-paper+near-field``, ``taric+near-field``). Off by
    default: on the project's reduced protocol it ended Wild's takeovers (30 -> 0 % on the project's
    memory) but turned them into timeouts and stuck robots, SR +2 episodes in 30 on the project's
    memory and none on the paper's, and Suburban's curb takeovers stayed (README, "Beyond the
    paper"); it slows the robot to what recent views have seen clear."""
    horizon_m: float = 3.0
    """A sector verdict vouches for its wedge of ground from the frame's nearest visible ground out
    to this range from the capture camera. Project decision: the sector prompt asks about "the
    ground a few metres ahead" (``taric.perception.prompts``), and a thin barrier beyond a few
    metres is a few pixel rows that the rest of the near field outweighs in any model's answer:
    the simulated model caps a sector for a barrier on 5 % of its near field within 4 m, which a
    0.5 m curb line crossing the sector reaches only within about 3.4 m (128 / d^2 of its ~219
    near-field rows at 640 x 480), less when it runs obliquely. 4 m (the barrier range) was tried
    first: on the project's Suburban episodes the robot met curbs that views 3.6-4 m away had
    called clear."""
    memory_m: float = 8.0
    """A view is forgotten once the robot has driven this far since its capture (the path between
    the capture positions of later views): about three perception periods of driving at 0.8 m/s.
    Short-lived because odometry drifts with the distance driven, and by distance, not time,
    because a robot that waits or turns in place keeps the ground it saw on its way there: the
    band beside its wheels is in no view taken since."""
    max_views: int = 64
    """At most this many views are kept (the newest): a bound on the readout's cost while the robot
    turns on the spot (a view from the same pose replaces the older one)."""
    min_clearance_m: float = 0.5
    """A heading is executable when the ground along it from the current pose is seen clear at
    least this far; otherwise the next traversable sector (G's order) that is. If none is, the
    robot holds for the next view when some of them only lacks a view of its ground, and turns
    in place to look for a way (a detour, as when no sector is traversable) when every one is
    seen blocked. Project decision: a robot's length."""
    max_held_views: int = 3
    """Recovery: after this many consecutive views with the robot held or turned by the map (no
    traversable sector clear from where it stands), every view but the newest is forgotten, so the
    newest view's verdicts decide. The sector verdicts are wedges, not cells: an older view's
    blocked wedge may cover the ground around a robot that stopped in it, from every side, and a
    robot held by it would wait for ever. Project decision: three views, 8.4 s."""
    step_m: float = 0.25
    """Spacing of the points read along a heading (half a scene cell of 0.5 m)."""
    lookahead_m: float = 6.0
    """The farthest a clearance is measured."""
    blind_m: float = 1.25
    """Around a view's capture position the ground no view covers (a forward camera 0.8 m up with a
    90 deg field of view first sees the ground 1.07 m ahead) counts as clear: the robot stood there.
    Project decision: that 1.07 m plus a half step."""

    def __post_init__(self) -> None:
        _require(isinstance(self.enabled, bool), f"enabled must be a bool, actual value: {self.enabled!r}")
        _require_count(self, "max_views", 1)
        _require_count(self, "max_held_views", 1)
        for name in ("horizon_m", "memory_m", "step_m", "lookahead_m"):
            value = getattr(self, name)
            _require(
                math.isfinite(value) and value > 0.0, f"{name} must be finite and > 0, actual value: {value}"
            )
        for name in ("min_clearance_m", "blind_m"):
            value = getattr(self, name)
            _require(
                math.isfinite(value) and value >= 0.0,
                f"{name} must be finite and >= 0, actual value: {value}",
            )
        _require(
            self.min_clearance_m <= self.lookahead_m,
            f"min_clearance_m ({self.min_clearance_m}) must be <= lookahead_m ({self.lookahead_m})",
        )


@dataclass(frozen=True, kw_only=True)
class MemoryConfig:
    """World-aligned 3D particle cue memory and its cone readout (paper Sec. III-B)."""

    kind: Literal["3d", "2d"] = "3d"
    """``"3d"``: the paper's particle memory. ``"2d"``: ablation "w/o 3D Cue Memory", a
    robot-centric direction memory (the last goal bearing, rotated with odometry yaw but blind to
    translation), read out with the narrowest cone."""
    n_particles: int = 200
    """M particles."""
    sigma_proc_m: float = 0.1
    """Diffusion added to every particle at each visible update."""
    sigma_obs_px: float = 15.0
    """Reprojection likelihood std, in pixels of a ``sigma_obs_ref_width_px`` wide image."""
    sigma_obs_ref_width_px: int = 640
    """Project decision: sigma_obs scales linearly with the image width (the paper gives 15 px
    for a 640x480 input), i.e. it is a fixed fraction of the horizontal field of view."""
    sigma_init_m: float = 1.0
    """Isotropic std of the initial particle cloud (paper bootstrap)."""
    min_baseline_m: float = 0.5
    """Minimum distance between the two bootstrap camera positions."""
    ess_fraction: float = 0.5
    """Systematic resampling when ESS < ess_fraction * M."""
    bootstrap: Literal["robust", "paper"] = "robust"
    """``"paper"``: the paper's exact memory (bootstrap from the first two visible poses >=
    min_baseline_m apart, midpoint, isotropic sigma_init_m cloud; plain systematic resampling).
    ``"robust"`` (default, project extension): waits for ``min_parallax_rad`` of parallax between
    two mutually consistent rays, spreads the initial particles along the ray by the
    triangulation's depth uncertainty (in inverse depth), replays the rays buffered meanwhile, and
    regularises resampling with a mean- and covariance-preserving jitter. See ``taric.memory``."""
    regularised_resampling: bool = True
    """Robust preset (``taric.memory`` step 5): resampling adds kernel jitter in the current camera's
    inverse-depth coordinates, so that the cloud refills along the ray as the posterior contracts.
    False: the paper's plain systematic resampling."""
    outlier_gating: bool = True
    """Robust preset (``taric.memory`` step 6): a visible observation no particle explains leaves the
    weights alone, and ``reinit_after`` consecutive ones bootstrap a new belief that replaces the
    old one. False: the paper's filter weighs every observation."""
    negative_evidence: bool = True
    """Robust preset (``taric.memory`` step 7): ``release_after`` steps that looked at the belief
    (within ``release_radius_m``) without seeing the goal drop it. False: the paper's memory is only
    fed visible steps."""
    min_parallax_rad: float = math.radians(2.0)
    """Robust bootstrap: the angle two bootstrap rays must make at the triangulated point."""
    max_buffered_rays: int = 32
    """Robust bootstrap: visible rays kept while waiting for parallax."""
    max_range_m: float = 1500.0
    """Robust preset: the farthest a goal may be; triangulations beyond it are not used, and
    neither the initial cloud nor the resampling jitter places particles farther along a ray."""
    reinit_after: int = 3
    """Robust preset: visible observations that no particle explains (none in front of the camera
    within ``reinit_gate_sigmas`` sigma_obs of o_t) are outliers and leave the weights alone; once
    this many consecutive outliers bootstrap a new belief, it replaces the old one. 0 disables
    gating and restarts. Project extension: the paper's filter, with 0.1 m diffusion, cannot
    leave a wrong belief (paper failure mode 2)."""
    reinit_gate_sigmas: float = 5.0
    """Robust preset: reprojection distance, in sigma_obs, beyond which a particle does not explain o_t."""
    release_radius_m: float | None = 8.0
    """Robust preset, negative evidence (project extension; the paper is silent on arriving at a
    belief with nothing there): a step whose goal cue stays below the gate *looked at* the belief
    when the memory mean lies in front of the camera, within this horizontal distance, in the
    image columns the goal was searched in. After ``release_after`` such steps with no visible
    step between them the belief is dropped and guidance returns to exploration (the next visible
    cues bootstrap a new one). Why: a belief triangulated on a distractor sits where no goal is,
    and the literal readout steers into it for ever: the robot circles the point until the budget
    ends. At 8 m a 2-4 m goal spans 80-160 px, which no gate misses twice in view; but there is no
    line-of-sight test, so a real goal hidden behind an obstacle within 8 m is released too (and
    bootstraps again once seen). None disables."""
    release_after: int = 2
    """Robust preset: steps that looked at the belief and saw no goal before it is dropped."""
    drift_yaw_rw_rad_per_sqrt_m: float = 0.0
    """Drift-aware memory (project extension, ``ParticleCueMemory.drift``): the odometry's yaw
    random walk the memory allows for, rad per sqrt(m) driven; at every step each particle turns
    about the robot by N(0, rw^2 d) for the d metres driven since the previous step. 0 (the
    default, the paper): no such noise. The addition's value is the benchmark's drift setting's,
    ``taric.sim.robot.DriftConfig.typical()`` (0.002). Off by default: on the project's reduced
    protocol (drift-free) it lost one Wild episode in 30 on the project's memory and changed
    nothing on the paper's; under the drift setting it changed nothing on the paper's method either
    (README, "Beyond the paper")."""
    drift_scale_error: float = 0.0
    """Drift-aware memory: the odometry's relative distance error the memory allows for; each
    particle shifts by N(0, (scale d)^2) per horizontal axis. The addition's value: 0.01."""
    theta_min_rad: float = math.radians(15.0)
    """Cone half-angle at zero uncertainty."""
    theta_max_rad: float = math.radians(60.0)
    """Cone half-angle as uncertainty grows without bound."""
    gamma_m2: float = 1.0
    """Uncertainty scale of the cone: theta = theta_min + (1 - exp(-c / gamma)) (theta_max - theta_min)."""

    def __post_init__(self) -> None:
        _require(self.kind in ("3d", "2d"), f"kind must be '3d' or '2d', actual value: {self.kind!r}")
        _require(
            self.bootstrap in ("robust", "paper"),
            f"bootstrap must be 'robust' or 'paper', actual value: {self.bootstrap!r}",
        )
        for name in ("regularised_resampling", "outlier_gating", "negative_evidence"):
            value = getattr(self, name)
            _require(isinstance(value, bool), f"{name} must be a bool, actual value: {value!r}")
        _require_count(self, "n_particles", 2)
        for name in ("sigma_proc_m", "min_baseline_m", "min_parallax_rad", "drift_scale_error"):
            value = getattr(self, name)
            _require(value >= 0.0, f"{name} must be >= 0, actual value: {value}")
        _require(
            math.isfinite(self.drift_yaw_rw_rad_per_sqrt_m) and self.drift_yaw_rw_rad_per_sqrt_m >= 0.0,
            "drift_yaw_rw_rad_per_sqrt_m must be finite and >= 0, actual value: "
            f"{self.drift_yaw_rw_rad_per_sqrt_m}",
        )
        for name in ("sigma_obs_px", "sigma_init_m", "gamma_m2", "max_range_m"):
            value = getattr(self, name)
            _require(value > 0.0, f"{name} must be > 0, actual value: {value}")
        _require(
            self.sigma_obs_ref_width_px > 0,
            f"sigma_obs_ref_width_px must be > 0, actual value: {self.sigma_obs_ref_width_px}",
        )
        _require(
            0.0 < self.ess_fraction <= 1.0,
            f"ess_fraction must be in (0, 1], actual value: {self.ess_fraction}",
        )
        _require_count(self, "reinit_after", 0)
        _require(
            self.release_radius_m is None or self.release_radius_m > 0.0,
            f"release_radius_m must be None or > 0, actual value: {self.release_radius_m}",
        )
        _require_count(self, "release_after", 1)
        _require(
            self.reinit_gate_sigmas > 0.0,
            f"reinit_gate_sigmas must be > 0, actual value: {self.reinit_gate_sigmas}",
        )
        _require(
            self.max_buffered_rays >= 2,
            f"max_buffered_rays must be >= 2, actual value: {self.max_buffered_rays}",
        )
        _require(
            0.0 <= self.theta_min_rad <= self.theta_max_rad <= math.pi,
            "need 0 <= theta_min_rad <= theta_max_rad <= pi, actual values: "
            f"{self.theta_min_rad}, {self.theta_max_rad}",
        )

    def sigma_obs_px_for(self, image_width_px: int) -> float:
        """sigma_obs in pixels for an image of this width (linear scaling, see the field)."""
        return self.sigma_obs_px * image_width_px / self.sigma_obs_ref_width_px

    @classmethod
    def robust(cls, **overrides: object) -> MemoryConfig:
        """The default memory: the robust bootstrap with regularised resampling, outlier gating and
        negative evidence (``taric.memory`` steps 1-7); ``overrides`` replace fields."""
        return cls(**overrides)  # type: ignore[arg-type]

    @classmethod
    def paper(cls, **overrides: object) -> MemoryConfig:
        """The paper's memory exactly: its bootstrap, plain resampling, every visible observation
        weighed, no negative evidence; ``overrides`` replace fields."""
        return cls(**{**PAPER_MEMORY, **overrides})  # type: ignore[arg-type]


@dataclass(frozen=True, kw_only=True)
class StopConfig:
    """When a method judges that it has arrived (self-stop; ``taric.reading.apparent_goal_point``).

    The paper's success is a final distance below 3 m with the goal visible, so a method must stop
    there itself. What every method has for it is the goal's *apparent position*: the lowest row
    of fine goal tiles that show the goal is where the goal meets the ground, and that row's ray
    meets the ground plane under the robot at a range the camera's height fixes (a monocular
    ground-contact range). The frame's goal point is carried to the current pose by odometry, so
    the stop does not wait for the next frame: the robot stops when that point is within
    ``range_m``.
    """

    enabled: bool = True
    """False: the method never stops itself (an episode then ends by takeover, stuck or timeout)."""
    range_m: float = 2.0
    """Stop when the goal's estimated ground point is within this of the robot. Project decision:
    the success radius (3 m) is to the goal's centre, while the foot a camera sees is the goal's
    near face, about half the goal's size closer (the scenes' goals are 1.5-3.5 m wide: 0.75-1.75
    m), so 3 m less 1 m. The estimate is an upper bound quantised by the 8 fine-tile rows of a
    480 px image (the top edges of rows 5 and 6 at 4.3 m and 2.1 m for a camera 0.8 m high with a
    320 px focal length; a foot in row 4 or higher has no bound, the bottom row never counts:
    ``apparent_goal_point``), and is carried to the current pose by odometry, so a goal seen in row
    5 stops the robot once it has come 2.3 m closer. Why the bound: with the row's centre instead
    (2.8 m for row 5, whose foot may lie anywhere in 2.1-4.3 m), a stop "within 2 m" was often
    not; on the project's reduced protocol (seed 0, 30 episodes per scene, 11 methods) the
    centre gave 61 false stops (at commit 4c8ece0), 44 of them 3-10 m from the goal's centre; the
    bound 40 and 29 (the archived run, docs/results/taric-selfstop-2026-12-20.tar.gz)."""
    tile_score: float = 0.5
    """A fine goal tile with at least this raw score shows the goal (the level at which a tile
    holds a few goal pixels in the simulator's perception, as ``NoMaDStyleConfig.near_tile_score``)."""
    memory_gate_m: float | None = None
    """TARIC's stop (``TaricNavigator.arrived``): with a value, the memory's belief gives the range
    when its mean lies within this of the frame's apparent goal point (the two agree that this is
    the goal), otherwise the apparent point does; a belief alone never stops the robot. None
    (the default): the apparent point, as for every method. Project decision, measured on the
    project's Wild episodes 0-9 of seed 0 (TARIC with the oracle exploration bearing, so that
    most units come near their goal; at the time the point was a tile row's centre and the range
    2.5 m): with 5 m, the belief agreed with the frame at every stop but lay 4-5 m off the goal
    near it (the triangulated belief is coarser than one close frame's ground contact), and
    turned a stop whose frame point lay 0.9 m from the goal into one 6.8 m from the goal."""

    def __post_init__(self) -> None:
        _require(isinstance(self.enabled, bool), f"enabled must be a bool, actual value: {self.enabled!r}")
        _require(
            math.isfinite(self.range_m) and self.range_m > 0.0,
            f"range_m must be finite and > 0, actual value: {self.range_m}",
        )
        _require(
            0.0 < self.tile_score <= 1.0, f"tile_score must be in (0, 1], actual value: {self.tile_score}"
        )
        _require(
            self.memory_gate_m is None or (math.isfinite(self.memory_gate_m) and self.memory_gate_m >= 0.0),
            f"memory_gate_m must be finite and >= 0 or None, actual value: {self.memory_gate_m}",
        )


class _PaperMemoryFields(TypedDict):
    """The types of ``PAPER_MEMORY``'s entries, so that ``replace(memory, **PAPER_MEMORY)`` type-checks."""

    bootstrap: Literal["robust", "paper"]
    regularised_resampling: bool
    outlier_gating: bool
    negative_evidence: bool


PAPER_MEMORY: _PaperMemoryFields = {
    "bootstrap": "paper",
    "regularised_resampling": False,
    "outlier_gating": False,
    "negative_evidence": False,
}
"""The ``MemoryConfig`` fields that make the paper's memory of the robust one."""


@dataclass(frozen=True, kw_only=True)
class TaricConfig:
    """Everything the navigator needs; defaults are the paper's Scout Mini settings."""

    cues: CueConfig = field(default_factory=CueConfig)
    traversability: TraversabilityConfig = field(default_factory=TraversabilityConfig)
    memory: MemoryConfig = field(default_factory=MemoryConfig)
    stop: StopConfig = field(default_factory=StopConfig)
    """Self-stop, shared by every method (``StopConfig``)."""
    gate: GateConfig = field(default_factory=GateConfig)
    """Gate precision (project extension; the evidence floor on by default, temporal consistency off:
    ``GateConfig``)."""
    progress: ProgressConfig = field(default_factory=ProgressConfig)
    """Instruction progress (project extension; off by default, see ``ProgressConfig``)."""
    near_field: NearFieldConfig = field(default_factory=NearFieldConfig)
    """Latency-proof grounding (project extension; off by default, see ``NearFieldConfig.enabled``)."""

    @classmethod
    def for_platform(cls, platform: str, **overrides: object) -> TaricConfig:
        """The paper's preset for ``"scout_mini"`` (tau_trav 0.7) or ``"go1"`` (tau_trav 0.5).

        ``overrides`` replace top-level fields (``cues=``, ``traversability=``, ``memory=``, ``stop=``); a
        given ``traversability`` keeps its own fields except tau_trav, which the platform sets.
        """
        if platform not in PLATFORM_TAU_TRAV:
            raise ValueError(
                f"platform must be one of {sorted(PLATFORM_TAU_TRAV)}, actual value: {platform!r}"
            )
        unknown = set(overrides) - {f.name for f in fields(cls)}
        if unknown:
            raise TypeError(f"unknown TaricConfig fields: {sorted(unknown)}")
        config = cls(**overrides)  # type: ignore[arg-type]
        trav = replace(config.traversability, tau_trav=PLATFORM_TAU_TRAV[platform])
        return replace(config, traversability=trav)

    def without_additions(self) -> TaricConfig:
        """This config with every addition beyond the paper switched off (``ADDITIONS``): the
        paper's method on this config's other settings."""
        return replace(
            self,
            gate=replace(self.gate, evidence_floor=None, consistency_rad=None),
            near_field=replace(self.near_field, enabled=False),
            progress=replace(self.progress, enabled=False),
            memory=replace(self.memory, drift_yaw_rw_rad_per_sqrt_m=0.0, drift_scale_error=0.0),
        )

    def with_addition(self, name: str) -> TaricConfig:
        """This config with one addition beyond the paper switched on at its documented value
        (``ADDITIONS``), whatever its default."""
        if name == "evidence_floor":
            return replace(self, gate=replace(self.gate, evidence_floor=EVIDENCE_FLOOR))
        if name == "consistency":
            return replace(self, gate=replace(self.gate, consistency_rad=CONSISTENCY_RAD))
        if name == "near_field":
            return replace(self, near_field=replace(self.near_field, enabled=True))
        if name == "progress":
            return replace(self, progress=replace(self.progress, enabled=True))
        if name == "drift_aware":
            memory = replace(
                self.memory,
                drift_yaw_rw_rad_per_sqrt_m=DRIFT_YAW_RW_RAD_PER_SQRT_M,
                drift_scale_error=DRIFT_SCALE_ERROR,
            )
            return replace(self, memory=memory)
        raise ValueError(f"addition must be one of {list(ADDITIONS)}, actual value: {name!r}")

    def ablation(self, name: str) -> TaricConfig:
        """The paper's ablations by name: ``"full"``, ``"no_cue_extraction"``, ``"2d_memory"``,
        ``"no_grounding"``; two presets of the paper's literal text: ``"paper_bootstrap"``
        (the exact memory bootstrap, every addition beyond the paper off) and ``"paper_literal"``
        (that bootstrap and the coarse-tile focus pixel); ``"paper_plus_<addition>"``, the
        paper's method with one addition (``ADDITIONS``), ``"full_plus_<addition>"`` this config
        with one, ``"all_additions"`` this config with every addition on, ``"no_additions"`` with
        every one off (the project's method without the evidence floor, its one addition on by
        default) and ``"paper_plus_all"`` the paper's method with every one."""
        if name == "full":
            return self
        if name == "no_cue_extraction":
            return replace(self, cues=replace(self.cues, exploration_cue=False))
        if name == "2d_memory":
            return replace(self, memory=replace(self.memory, kind="2d"))
        if name == "no_grounding":
            return replace(self, traversability=replace(self.traversability, grounding=False))
        if name == "paper_bootstrap":
            return replace(self, memory=replace(self.memory, **PAPER_MEMORY)).without_additions()
        if name == "all_additions":
            config = self
            for addition in ADDITIONS:
                config = config.with_addition(addition)
            return config
        if name == "no_additions":
            return self.without_additions()
        if name == "paper_plus_all":
            return self.ablation("paper_bootstrap").ablation("all_additions")
        if name.startswith("paper_plus_") and name[len("paper_plus_") :] in ADDITIONS:
            return self.ablation("paper_bootstrap").with_addition(name[len("paper_plus_") :])
        if name.startswith("full_plus_") and name[len("full_plus_") :] in ADDITIONS:
            return self.with_addition(name[len("full_plus_") :])
        if name == "paper_literal":
            return replace(
                self, cues=replace(self.cues, focus="coarse"), memory=replace(self.memory, **PAPER_MEMORY)
            ).without_additions()
        raise ValueError(f"ablation must be one of {list(ABLATIONS)}, actual value: {name!r}")
