"""Value types shared by the navigator, perception backends, simulator and runtime."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from taric.geometry import PinholeCamera, check_pose

__all__ = ["Guidance", "Mode", "Observation", "Phrases", "check_scores"]

Mode = Literal["goal", "memory", "exploration", "oracle"]
"""Where a heading came from: the goal cue, the memory, the exploration cue, or ("oracle") the ground
truth route of a reference policy (``taric.policies.reference``), never a method's."""


@dataclass(frozen=True, kw_only=True)
class Phrases:
    """The instruction decomposed by the VLM: goal phrase x_g and exploration phrase x_e."""

    goal: str
    """x_g, e.g. "red library entrance"."""
    exploration: str
    """x_e, e.g. "path between teaching building and lawn, through the woods"."""

    def __post_init__(self) -> None:
        for name in ("goal", "exploration"):
            value = getattr(self, name)
            if not isinstance(value, str):
                raise TypeError(f"Phrases.{name} must be a str, actual type: {type(value).__name__}")
        if not self.goal.strip():
            raise ValueError(f"Phrases.goal must not be empty, actual value: {self.goal!r}")


@dataclass(frozen=True, kw_only=True, eq=False)
class Observation:
    """One camera frame with the poses at its capture time.

    ``extras`` holds optional privileged data a simulator may attach (depth, labels, ground
    truth); the navigator never reads it, sim-grounded perception may.
    """

    rgb: NDArray[np.uint8]
    """(height, width, 3) uint8 image matching ``camera``."""
    stamp_s: float
    """Capture time, seconds."""
    camera: PinholeCamera
    """Intrinsics of ``rgb``."""
    world_from_cam: NDArray[np.float64]
    """Camera optical frame in the world at capture time (odometry frame on a robot)."""
    world_from_base: NDArray[np.float64]
    """Robot base in the world at capture time."""
    extras: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.camera, PinholeCamera):
            raise TypeError(f"camera must be a PinholeCamera, actual type: {type(self.camera).__name__}")
        rgb = np.asarray(self.rgb)
        expected = (self.camera.height, self.camera.width, 3)
        if rgb.shape != expected:
            raise ValueError(f"rgb must have shape {expected} to match the camera, actual shape: {rgb.shape}")
        if rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be uint8, actual dtype: {rgb.dtype}")
        if not math.isfinite(self.stamp_s):
            raise ValueError(f"stamp_s must be finite, actual value: {self.stamp_s}")
        for name in ("world_from_cam", "world_from_base"):
            pose = check_pose(getattr(self, name), name).copy()  # own it: callers may reuse buffers
            pose.setflags(write=False)
            object.__setattr__(self, name, pose)


@dataclass(frozen=True, kw_only=True, eq=False)
class Guidance:
    """The navigator's per-step output (paper Eq. 3 plus the memory readout).

    Angles are world yaw (radians, counter-clockwise from east) unless named ``*_rel_rad``.
    ``heading_rad`` is the executable heading D_exec to track. When ``turn_in_place`` is set the
    controller rotates on the spot to ``turn_target_rad`` without moving forward: the bearing is
    outside the field of view (then ``heading_rad`` is that bearing), or no sector in view is
    traversable (then ``heading_rad`` is None and the target turns the camera by one field of
    view towards the bearing's side to look for a way).
    """

    stamp_s: float
    """Capture time of the perception result this guidance comes from."""
    visible: bool
    """visible_t: the goal cue passed the visibility gate."""
    mode: Mode
    """Which bearing drove the heading: goal cue, memory readout, or exploration fallback."""
    bearing_rad: float | None
    """Semantic bearing d_cue (goal / memory / exploration), world yaw."""
    heading_rad: float | None
    """Executable heading D_exec, world yaw; None when nothing is traversable."""
    turn_in_place: bool
    """True when the controller should rotate in place (bearing outside the field of view, or
    no traversable sector in view)."""
    turn_target_rad: float | None
    """World yaw to rotate to in place, when ``turn_in_place``."""
    focus_px: NDArray[np.float64] | None
    """o_t, the goal focus pixel (u, v), when visible."""
    memory_mean: NDArray[np.float64] | None
    """Weighted particle mean p_hat in the world, once the memory exists."""
    memory_uncertainty: float | None
    """c_t, trace of the weighted particle covariance, m^2."""
    cone_half_angle_rad: float | None
    """theta_t of the memory readout cone, in memory mode."""
    traversable: NDArray[np.bool_]
    """Sector mask (index 0 = leftmost sector) used by the grounding."""
    sector_mean: NDArray[np.float64]
    """mu_i of the traversability profile."""
    sector_std: NDArray[np.float64]
    """sigma_i of the traversability profile."""
    perception_ok: bool = True
    """False when a perception call failed or returned malformed scores this step."""
    stop: bool = False
    """The method judges that it has arrived (self-stop): the controller halts the robot, and a
    simulated episode ends here (``taric.sim.episode``, stop rule "self")."""
    clearance_m: float | None = None
    """How far along ``heading_rad`` from the pose this guidance was read at the ground has been
    seen clear (``taric.nearfield``, latency-proof grounding); the control layer stops forward
    motion once the robot has driven that far. None: not checked (drive on the heading)."""


def check_scores(scores: object, n_expected: int, name: str = "scores") -> NDArray[np.float64]:
    """Validate a perception reply: ``n_expected`` finite scores in [0, 1], returned as float64.

    Raises ValueError naming ``name`` and the offending value otherwise.
    """
    try:
        array = np.asarray(scores, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be numeric, actual value: {scores!r}") from error
    if array.shape != (n_expected,):
        raise ValueError(f"{name} must have shape ({n_expected},), actual shape: {array.shape}")
    # two reductions for a valid reply (asked ~10 times a perception update): a NaN makes the
    # minimum or the maximum NaN, and every comparison with NaN is False
    if array.size and not (array.min() >= 0.0 and array.max() <= 1.0):
        if not np.all(np.isfinite(array)):
            raise ValueError(f"{name} must be finite, actual value: {array}")
        raise ValueError(f"{name} must lie in [0, 1], actual value: {array}")
    return array
