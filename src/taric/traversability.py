"""Sector traversability profile and the grounding operator G (paper Sec. III-A.3, III-B.4).

Sectors split the camera's horizontal field of view into N equal angular widths. Angles are
relative to the camera's forward axis, positive = left; **sector 0 is the leftmost** (it is the
left-most strip of the image, so sectors read left to right in the image as their index grows).
Sectors are laid symmetrically about the optical axis over ``hfov_rad``; with a principal point
off the image centre, a sliver at one image edge lies outside every sector (and counts as out of
view), which is negligible for calibrated cameras.

Decisions where the paper is silent:

* sigma_i is the population std of the last ``TraversabilityConfig.std_window`` raw scores of
  sector i (0 after one update); mu_i starts at the first raw score, then follows the EMA.
* When no sector qualifies, ``ground_bearing`` returns None; the navigator then falls back
  (memory cone -> exploration heading -> turn in place), see ``taric.navigator``.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from taric.config import TraversabilityConfig
from taric.geometry import PinholeCamera, camera_yaw, relative_to_camera, wrap_angle
from taric.types import check_scores

__all__ = [
    "DetourGrounding",
    "TraversabilityProfile",
    "ground_bearing",
    "sector_centers_rad",
    "sector_columns_px",
    "sector_edges_rad",
    "sector_index",
]


def _check_fov(hfov_rad: float, n: int) -> None:
    if not (0.0 < hfov_rad < 2.0 * np.pi):
        raise ValueError(f"hfov_rad must be in (0, 2 pi), actual value: {hfov_rad}")
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive int, actual value: {n!r}")


def sector_edges_rad(hfov_rad: float, n: int) -> NDArray[np.float64]:
    """The n + 1 sector boundaries from +hfov/2 (left edge) down to -hfov/2 (right edge)."""
    _check_fov(hfov_rad, n)
    return _sector_edges(float(hfov_rad), int(n)).copy()


@functools.lru_cache(maxsize=64)
def _sector_edges(hfov_rad: float, n: int) -> NDArray[np.float64]:
    """``sector_edges_rad`` of checked arguments, memoised (``np.linspace`` costs ~10 us, and the
    same camera's edges are asked for at every perception update); callers get a copy."""
    return np.linspace(hfov_rad / 2.0, -hfov_rad / 2.0, n + 1)


def sector_centers_rad(hfov_rad: float, n: int) -> NDArray[np.float64]:
    """Centre angle of each of n equal sectors, index 0 leftmost (largest positive angle)."""
    edges = sector_edges_rad(hfov_rad, n)
    return (edges[:-1] + edges[1:]) / 2.0


def sector_index(angle_rel_rad: float, hfov_rad: float, n: int) -> int | None:
    """The sector containing a camera-relative angle, None outside the field of view."""
    _check_fov(hfov_rad, n)
    angle = float(wrap_angle(angle_rel_rad))
    if abs(angle) > hfov_rad / 2.0:
        return None
    return min(int((hfov_rad / 2.0 - angle) / (hfov_rad / n)), n - 1)


def sector_columns_px(camera: PinholeCamera, n: int) -> NDArray[np.float64]:
    """Pixel column bounds (n, 2) = (u_left, u_right) of each sector in the image (for backends
    that crop or overlay sectors). Equal angles are unequal pixel widths under a pinhole."""
    edges = sector_edges_rad(camera.hfov_rad, n)
    columns = np.clip(camera.column_of_relative_angle(edges), 0.0, float(camera.width))
    return np.stack([columns[:-1], columns[1:]], axis=1)


class TraversabilityProfile:
    """Per-sector EMA mean and recent-score std (paper Sec. III-A.3).

    ``update(scores)`` takes one raw VLM score per sector in [0, 1]:
    mu_i <- (1 - beta) mu_i + beta s_i, sigma_i = std of the last ``std_window`` raw scores.
    A sector is traversable iff mu_i - lambda sigma_i >= tau_trav.
    """

    def __init__(self, n_sectors: int, config: TraversabilityConfig | None = None) -> None:
        self.config = config if config is not None else TraversabilityConfig(n_sectors=n_sectors)
        if n_sectors != self.config.n_sectors:
            raise ValueError(f"n_sectors ({n_sectors}) must equal config.n_sectors ({self.config.n_sectors})")
        self.n_sectors = n_sectors
        self._history: deque[NDArray[np.float64]] = deque(maxlen=self.config.std_window)
        self._mean = np.zeros(n_sectors)
        self._std: NDArray[np.float64] | None = None
        """sigma_i of the current history, computed on first use (it is read at every guidance
        step and changes only with ``update`` and ``reset``)."""
        self._anchor_yaw_rad: float | None = None
        """Camera yaw where the current history began (``update_facing``)."""

    @property
    def n_updates(self) -> int:
        """Raw score vectors in the current history window (0 after ``reset``)."""
        return len(self._history)

    def reset(self) -> None:
        """Forget all scores (e.g. after the camera turned past ``reset_yaw_rad``)."""
        self._history.clear()
        self._mean = np.zeros(self.n_sectors)
        self._std = None
        self._anchor_yaw_rad = None

    def update(self, scores: ArrayLike) -> None:
        """Fold one raw score vector (length N, values in [0, 1]) into the profile."""
        raw = check_scores(scores, self.n_sectors, "sector scores")
        beta = self.config.beta
        self._mean = raw.copy() if not self._history else (1.0 - beta) * self._mean + beta * raw
        self._history.append(raw)
        self._std = None

    def update_facing(self, scores: ArrayLike | None, cam_yaw_rad: float, reset_yaw_rad: float) -> None:
        """``update`` for a camera that turns: sector scores are camera-relative, so the history
        restarts once the camera yaw is more than ``reset_yaw_rad`` from where the history began
        (turns add up: measured from the start, not step to step), also when this step's scores
        failed (``scores`` None), so that an old mask is never read in a turned frame."""
        if (
            self._anchor_yaw_rad is not None
            and abs(wrap_angle(cam_yaw_rad - self._anchor_yaw_rad)) > reset_yaw_rad
        ):
            self.reset()
        if scores is None:
            return
        if self._anchor_yaw_rad is None:
            self._anchor_yaw_rad = cam_yaw_rad
        self.update(scores)

    @property
    def mean(self) -> NDArray[np.float64]:
        """mu_i (zeros before the first update: nothing is known to be traversable)."""
        return self._mean.copy()

    @property
    def std(self) -> NDArray[np.float64]:
        """sigma_i over the recent raw scores (zeros with fewer than two updates)."""
        return self._current_std().copy()

    def _current_std(self) -> NDArray[np.float64]:
        if self._std is None:
            if len(self._history) < 2:
                self._std = np.zeros(self.n_sectors)
            else:
                self._std = np.std(np.stack(self._history), axis=0)
        return self._std

    def traversable_mask(self, tau_trav: float | None = None, lam: float | None = None) -> NDArray[np.bool_]:
        """mu_i - lam * sigma_i >= tau_trav (config values when not given); all False before any update."""
        tau = self.config.tau_trav if tau_trav is None else tau_trav
        risk = self.config.lam if lam is None else lam
        if not self._history:
            return np.zeros(self.n_sectors, dtype=bool)
        return self._mean - risk * self._current_std() >= tau


def ground_bearing(
    bearing_rad: float,
    centers_rad: ArrayLike,
    traversable: ArrayLike,
    cone_half_angle_rad: float | None = None,
    *,
    sector_width_rad: float | None = None,
) -> float | None:
    """The grounding operator G (paper Eq. 2) and its cone-restricted form G_theta (Eq. 8).

    All angles are camera-relative, positive = left. A bearing whose own sector (the one with
    the nearest centre, while the bearing lies within half a sector width of it) is traversable
    is kept unchanged; otherwise it snaps to the centre of the closest traversable sector. With
    ``cone_half_angle_rad`` only sectors whose centre is within the cone around the bearing
    qualify. Returns None when nothing qualifies. Ties go to the sector nearer straight ahead.
    ``sector_width_rad`` defaults to the spacing of the centres; it is required for one sector.
    ``traversable`` is a boolean mask (or 0/1 values), one per centre.
    """
    if not np.isfinite(bearing_rad):
        raise ValueError(f"bearing_rad must be finite, actual value: {bearing_rad}")
    centers = np.asarray(centers_rad, dtype=np.float64).ravel()
    mask = _as_mask(traversable)
    if centers.size == 0 or centers.shape != mask.shape or not np.all(np.isfinite(centers)):
        raise ValueError(
            f"centers_rad and traversable must be non-empty, finite and of equal length, actual shapes: "
            f"{centers.shape}, {mask.shape}"
        )
    if cone_half_angle_rad is not None and not (cone_half_angle_rad >= 0.0):
        raise ValueError(f"cone_half_angle_rad must be >= 0, actual value: {cone_half_angle_rad}")
    if sector_width_rad is None:
        if centers.size == 1:
            raise ValueError("sector_width_rad is required with a single sector centre")
        sector_width_rad = float(np.abs(np.diff(centers)).max())
    offsets = np.abs(wrap_angle(centers - bearing_rad))
    own = int(np.argmin(offsets))
    if mask[own] and offsets[own] <= sector_width_rad / 2.0 + 1e-12:
        return float(bearing_rad)
    candidates = mask.copy()
    if cone_half_angle_rad is not None:
        candidates &= offsets <= cone_half_angle_rad + 1e-12
    if not candidates.any():
        return None
    order = np.lexsort((np.abs(centers), offsets))
    best = next(int(i) for i in order if candidates[i])
    return float(centers[best])


class DetourGrounding:
    """A world-yaw bearing to ``(heading, turn_in_place, turn_target)`` with the detour latch, the
    grounding every method shares (decisions: ``taric.navigator`` module docstring).

    A bearing outside the field of view is turned to in place, unless a detour is latched: then it
    is grounded like any other. ``select`` None uses the bearing as the heading (no grounding);
    else ``select(rel)`` maps a camera-relative bearing to a camera-relative
    heading, or None when nothing qualifies (TARIC's G, a cone-restricted G, a baseline's rule).
    When it fails, ``soft=True`` returns (None, False, None) for the caller to fall back (TARIC's
    memory cone); otherwise a detour starts on the bearing's side (latched until it ends) and the
    robot turns in place by one field of view that way. A detour ends when a bearing in view is
    selected as it is, unless ``may_end_detour`` is False (the exploration fallback of a blocked
    memory cone), and at ``reset``.
    """

    def __init__(self, hfov_rad: float) -> None:
        if not (math.isfinite(hfov_rad) and 0.0 < hfov_rad < 2.0 * math.pi):
            raise ValueError(f"hfov_rad must be in (0, 2 pi), actual value: {hfov_rad!r}")
        self.hfov_rad = float(hfov_rad)
        self.side: float | None = None
        """+1 (left) or -1 (right) while a detour is latched, else None."""

    def reset(self) -> None:
        self.side = None

    def latch(self, rel_rad: float) -> None:
        """Start a detour on the side of a camera-relative bearing (no change if one is latched)."""
        if self.side is None:
            self.side = 1.0 if rel_rad >= 0.0 else -1.0

    def ground(
        self,
        bearing_rad: float,
        world_from_cam: NDArray[np.float64],
        select: Callable[[float], float | None] | None,
        *,
        soft: bool = False,
        may_end_detour: bool = True,
    ) -> tuple[float | None, bool, float | None]:
        cam_yaw = camera_yaw(world_from_cam)
        rel = relative_to_camera(bearing_rad, world_from_cam)
        outside = abs(rel) > self.hfov_rad / 2.0
        if outside and self.side is None:
            return bearing_rad, True, bearing_rad
        if select is None:  # no grounding: the bearing is the heading
            return bearing_rad, False, None
        selected = select(rel)
        if selected is not None:
            if may_end_detour and not outside and selected == rel:
                self.side = None
            return float(wrap_angle(cam_yaw + selected)), False, None
        if soft:
            return None, False, None
        self.latch(rel)
        assert self.side is not None  # latch sets it when no detour was latched
        return None, True, float(wrap_angle(cam_yaw + self.side * self.hfov_rad))


def _as_mask(traversable: ArrayLike) -> NDArray[np.bool_]:
    mask = np.asarray(traversable).ravel()
    if mask.dtype == np.bool_:
        return mask
    if mask.size and not np.isin(mask, (0, 1)).all():
        raise ValueError(f"traversable must be booleans or 0/1, actual value: {mask}")
    return mask.astype(bool)
