"""Traversability IoU of a perception backend against the simulator (paper, Table "trav_vlm_iou").

A backend answers ``score_sectors(obs, N)`` with one score per heading sector. Its answer becomes a
binary image mask: the sector's pixel columns (``taric.traversability.sector_columns_px``, rounded as
``SimPerception`` rounds them) inside the near-field ground region are marked traversable when the
backend calls the sector traversable. The ground truth is the simulator's traversable mask: the
rendered terrain label of each pixel, through ``taric.sim.world.TRAVERSABILITY``, at least the
platform's tau_trav. IoU = |pred & gt| / |pred | gt| over the region.

Decisions the paper leaves open:

* **Region.** The lower ``near_field_fraction`` (1/2) of the image, the part the sector question
  shows a VLM (``VLMConfig.near_field_fraction``), restricted to non-sky pixels no deeper than
  ``max_depth_m`` (12 m, ``SimPerceptionConfig.near_max_m``): the near field whose traversability
  the sector scores are about, not the horizon.
* **Sector decision.** One frame, so TARIC's rule mu - lambda sigma >= tau_trav has mu = s and
  sigma = 0: a sector is traversable iff its score s >= tau_trav.
* **Pooling.** The table's IoU pools the pixels of every view (sum of intersections over sum of
  unions, as segmentation benchmarks do); the per-view mean is reported too. A failing backend call
  counts as "no sector traversable" for that view (the navigator's degradation) and is counted.
* **Views.** Level cameras at ``camera_height_m`` where an episode may start
  (``taric.sim.episodes.start_mask``: ground the platform's own threshold calls traversable, clear
  of barriers by 1.5 m, so paths for the wheeled robot, paths and grass for the legged one),
  uniformly sampled cells and yaws from the given ``np.random.Generator``; the same views for
  every backend. A view whose two masks are both empty adds nothing to the pooled IoU.
* **Sector oracle.** The reference row ``sector oracle`` calls a sector traversable iff at least
  half of its region pixels are; its IoU is below 1 only by the sector resolution, the upper
  bound a sector-level backend can reach.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from taric.geometry import PinholeCamera, forward_camera_pose, pose_from_xy_yaw
from taric.perception.base import Perception
from taric.traversability import sector_columns_px
from taric.types import Observation

__all__ = [
    "ORACLE",
    "IoUConfig",
    "IoUResult",
    "evaluate_backend",
    "evaluate_backends",
    "ground_truth_mask",
    "iou",
    "iou_platform_table",
    "iou_table",
    "near_field_region",
    "oracle_traversable",
    "pool",
    "sample_views",
    "sector_mask",
]

ORACLE = "sector oracle"
"""Name of the reference row (see the module docstring)."""

_SKY = 255


@dataclass(frozen=True, kw_only=True)
class IoUConfig:
    """The camera, the region and the sectors of the IoU evaluation."""

    n_sectors: int = 10
    """N heading sectors (the paper's 10)."""
    near_field_fraction: float = 0.5
    """Lower share of the image rows in the region."""
    max_depth_m: float | None = 12.0
    """Deepest region pixel, m (None: no limit)."""
    image_width_px: int = 640
    image_height_px: int = 480
    hfov_deg: float = 90.0
    camera_height_m: float = 0.8
    max_range_m: float = 1200.0
    """Render range, m."""

    def __post_init__(self) -> None:
        if isinstance(self.n_sectors, bool) or not isinstance(self.n_sectors, int) or self.n_sectors < 1:
            raise ValueError(f"n_sectors must be an int >= 1, actual value: {self.n_sectors!r}")
        if not 0.0 < self.near_field_fraction <= 1.0:
            raise ValueError(
                f"near_field_fraction must be in (0, 1], actual value: {self.near_field_fraction}"
            )
        if self.max_depth_m is not None and not self.max_depth_m > 0.0:
            raise ValueError(f"max_depth_m must be > 0 or None, actual value: {self.max_depth_m}")

    def camera(self) -> PinholeCamera:
        return PinholeCamera.from_hfov(self.image_width_px, self.image_height_px, math.radians(self.hfov_deg))


@dataclass(frozen=True)
class IoUResult:
    """Pixel counts and per-view IoU of one backend over the views."""

    intersection_px: int
    union_px: int
    view_iou: tuple[float, ...]
    """IoU of each view (NaN where the view's union is empty)."""
    failures: int = 0
    """Failed backend calls (counted as no traversable sector)."""
    latency_s: tuple[float, ...] = field(default=(), compare=False)
    """Wall time of each call (informative, not deterministic)."""

    @property
    def iou(self) -> float:
        """Pooled IoU (NaN when no view has a traversable pixel in either mask)."""
        return self.intersection_px / self.union_px if self.union_px else math.nan

    @property
    def mean_view_iou(self) -> float:
        values = [v for v in self.view_iou if not math.isnan(v)]
        return float(np.mean(values)) if values else math.nan


def near_field_region(frame, config: IoUConfig) -> NDArray[np.bool_]:
    """(H, W) pixels of the near-field ground region of a frame (module docstring)."""
    terrain = np.asarray(frame.terrain)
    depth = np.asarray(frame.depth_m)
    height = terrain.shape[0]
    top = max(0, math.ceil(height * (1.0 - config.near_field_fraction) - 0.5))
    region = np.zeros(terrain.shape, dtype=bool)
    region[top:] = True
    region &= terrain != _SKY
    if config.max_depth_m is not None:
        region &= np.nan_to_num(depth, nan=np.inf) <= config.max_depth_m
    return region


def ground_truth_mask(frame, region: NDArray[np.bool_], tau_trav: float) -> NDArray[np.bool_]:
    """Region pixels whose rendered terrain class has ground-truth traversability >= tau_trav."""
    from taric.sim.world import TRAVERSABILITY

    table = np.zeros(256, dtype=np.float64)
    table[: len(TRAVERSABILITY)] = TRAVERSABILITY
    return region & (table[np.asarray(frame.terrain)] >= tau_trav - 1e-6)


def _sector_bounds(camera: PinholeCamera, n: int) -> NDArray[np.int64]:
    columns = np.clip(np.ceil(sector_columns_px(camera, n) - 0.5), 0, camera.width)
    return columns.astype(np.int64).reshape(n, 2)


def sector_mask(
    camera: PinholeCamera, traversable: Sequence[bool] | NDArray[np.bool_], region: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """Region pixels in the columns of the sectors called traversable (index 0 leftmost)."""
    flags = np.asarray(traversable, dtype=bool)
    if flags.ndim != 1 or flags.size < 1:
        raise ValueError(f"traversable must be a 1-D flag per sector, actual shape: {flags.shape}")
    if region.shape != (camera.height, camera.width):
        raise ValueError(f"region must be {(camera.height, camera.width)}, actual shape: {region.shape}")
    columns = np.zeros(camera.width, dtype=bool)
    for (left, right), flag in zip(_sector_bounds(camera, flags.size), flags, strict=True):
        columns[left:right] |= bool(flag)
    return region & columns[None, :]


def oracle_traversable(
    camera: PinholeCamera, truth: NDArray[np.bool_], region: NDArray[np.bool_], n: int
) -> NDArray[np.bool_]:
    """The sector oracle: sector i traversable iff >= half of its region pixels are (none: not)."""
    out = np.zeros(n, dtype=bool)
    for i, (left, right) in enumerate(_sector_bounds(camera, n)):
        total = int(region[:, left:right].sum())
        out[i] = total > 0 and 2 * int(truth[:, left:right].sum()) >= total
    return out


def iou(predicted: NDArray[np.bool_], truth: NDArray[np.bool_]) -> float:
    """|predicted & truth| / |predicted | truth|; NaN when both are empty."""
    union = int(np.logical_or(predicted, truth).sum())
    return int(np.logical_and(predicted, truth).sum()) / union if union else math.nan


def sample_views(world, platform: str, n: int, rng: np.random.Generator, config: IoUConfig | None = None):
    """``n`` (world_from_base, world_from_cam) of level cameras where ``platform``'s episodes may start."""
    from taric.sim.episodes import start_mask

    config = config or IoUConfig()
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ValueError(f"n must be an int >= 0, actual value: {n!r}")
    rows, cols = np.nonzero(start_mask(world, platform))
    if rows.size == 0:
        raise ValueError(f"world {world.name!r} has no ground a {platform} may occupy")
    pick = rng.integers(rows.size, size=n)
    yaws = rng.uniform(-math.pi, math.pi, size=n)
    views = []
    for index, yaw in zip(pick, yaws, strict=True):
        x, y = world.cell_center(rows[index], cols[index])
        base = pose_from_xy_yaw(float(x), float(y), float(yaw), float(world.ground_at(np.array([x, y]))))
        views.append((base, forward_camera_pose(base, config.camera_height_m)))
    return views


def _observation(frame, camera: PinholeCamera, base, cam, stamp_s: float) -> Observation:
    return Observation(
        rgb=frame.rgb,
        stamp_s=stamp_s,
        camera=camera,
        world_from_cam=cam,
        world_from_base=base,
        extras={"frame": frame, "world_from_cam_gt": cam},
    )


def evaluate_backends(
    backends: Mapping[str, Perception],
    world,
    views: Sequence[tuple[NDArray[np.float64], NDArray[np.float64]]],
    *,
    tau_trav: float,
    config: IoUConfig | None = None,
    oracle: bool = True,
    renderer=None,
) -> dict[str, IoUResult]:
    """IoU of each backend (and of the sector oracle) on the same rendered views."""
    import time

    from taric.sim.render import Renderer

    config = config or IoUConfig()
    camera = config.camera()
    renderer = renderer or Renderer(world, camera, max_range_m=config.max_range_m)
    names = ([ORACLE] if oracle else []) + list(backends)
    # per backend: intersection, union, the views' IoU, failures, the calls' latencies
    totals: dict[str, list[Any]] = {name: [0, 0, [], 0, []] for name in names}
    for number, (base, cam) in enumerate(views):
        frame = renderer.render(cam)
        region = near_field_region(frame, config)
        truth = ground_truth_mask(frame, region, tau_trav)
        obs = _observation(frame, camera, base, cam, float(number))
        for name in names:
            failed, start = False, time.perf_counter()
            if name == ORACLE:
                flags = oracle_traversable(camera, truth, region, config.n_sectors)
            else:
                try:
                    scores = np.asarray(backends[name].score_sectors(obs, config.n_sectors), dtype=float)
                    if scores.shape != (config.n_sectors,) or not np.all(np.isfinite(scores)):
                        raise ValueError(f"bad sector scores {scores!r}")
                    flags = scores >= tau_trav
                except Exception:  # a failing model is normal: no traversable sector, counted
                    flags, failed = np.zeros(config.n_sectors, dtype=bool), True
            elapsed = time.perf_counter() - start
            predicted = sector_mask(camera, flags, region)
            total = totals[name]
            total[0] += int(np.logical_and(predicted, truth).sum())
            total[1] += int(np.logical_or(predicted, truth).sum())
            total[2].append(iou(predicted, truth))
            total[3] += int(failed)
            total[4].append(elapsed)
    return {
        name: IoUResult(
            intersection_px=t[0], union_px=t[1], view_iou=tuple(t[2]), failures=t[3], latency_s=tuple(t[4])
        )
        for name, t in totals.items()
    }


def evaluate_backend(
    perception: Perception, world, views, *, tau_trav: float, config: IoUConfig | None = None, renderer=None
) -> IoUResult:
    """IoU of one backend on ``views`` (see ``evaluate_backends``)."""
    return evaluate_backends(
        {"backend": perception},
        world,
        views,
        tau_trav=tau_trav,
        config=config,
        oracle=False,
        renderer=renderer,
    )["backend"]


def pool(results: Sequence[IoUResult]) -> IoUResult:
    """One result of several view sets: pixel counts summed, views, failures and latencies joined."""
    if not results:
        raise ValueError("results must hold at least one IoUResult, actual value: []")
    return IoUResult(
        intersection_px=sum(r.intersection_px for r in results),
        union_px=sum(r.union_px for r in results),
        view_iou=tuple(v for r in results for v in r.view_iou),
        failures=sum(r.failures for r in results),
        latency_s=tuple(t for r in results for t in r.latency_s),
    )


def iou_platform_table(
    results: Mapping[str, Mapping[str, Mapping[str, IoUResult]]], tau: Mapping[str, float]
) -> tuple[str, str]:
    """(Markdown, LaTeX) of the pooled IoU per scene, platform and both platforms pooled.

    ``results`` is ``{scene: {platform: {backend: result}}}``, each platform on its own views at its
    own ``tau[platform]``; the "both" column pools the pixels of every platform's views (``pool``).
    The paper's Table II names the Wild scene but no platform, so a report shows every one.
    """
    scenes = list(results)
    columns: list[tuple[str, str | None]] = [
        (s, p) for s in scenes for p in [*results[s], None]
    ]  # per scene: each platform, then both
    backends = list(
        dict.fromkeys(name for s in scenes for by_backend in results[s].values() for name in by_backend)
    )

    def cell(scene: str, platform: str | None, name: str) -> str:
        found = [r[name] for p, r in results[scene].items() if name in r and platform in (None, p)]
        if not found or (platform is None and len(found) < len(results[scene])):
            return "-"
        value = pool(found).iou
        return "-" if math.isnan(value) else f"{value:.2f}"

    def title(scene: str, platform: str | None) -> str:
        return (
            f"{scene}, both platforms" if platform is None else f"{scene}, {platform} (tau {tau[platform]})"
        )

    def cells(name: str) -> list[str]:
        return [cell(scene, platform, name) for scene, platform in columns]

    titles = [title(scene, platform) for scene, platform in columns]
    header = "| Backend | " + " | ".join(titles) + " |"
    rows = [f"| {name} | " + " | ".join(cells(name)) + " |" for name in backends]
    markdown = "\n".join([header, "|---|" + "---|" * len(columns), *rows]) + "\n"
    latex = [
        r"\begin{tabular}{l" + "c" * len(columns) + "}",
        r"\toprule",
        "Backend & " + " & ".join(_latex(t) for t in titles) + r" \\",
        r"\midrule",
        *[f"{_latex(name)} & " + " & ".join(cells(name)) + r" \\" for name in backends],
        r"\bottomrule",
        r"\end{tabular}",
    ]
    return markdown, "\n".join(latex) + "\n"


def iou_table(results: Mapping[str, Mapping[str, IoUResult]]) -> tuple[str, str]:
    """(Markdown, LaTeX) of the IoU per backend, one column pair per scene: ``{scene: {backend: result}}``."""
    scenes = list(results)
    backends = list(dict.fromkeys(name for scene in scenes for name in results[scene]))

    def cell(scene: str, name: str) -> tuple[str, str, str]:
        result = results[scene].get(name)
        if result is None:
            return "-", "-", "-"
        latency = np.median(result.latency_s) if result.latency_s else math.nan
        pooled = "-" if math.isnan(result.iou) else f"{result.iou:.2f}"
        return pooled, f"{result.mean_view_iou:.2f}", f"{latency:.3f}"

    header = (
        "| Backend | " + " | ".join(f"{s} IoU | {s} mean view IoU | {s} latency (s)" for s in scenes) + " |"
    )
    rule = "|---|" + "---|" * (3 * len(scenes))
    rows = [
        f"| {name} | " + " | ".join(" | ".join(cell(s, name)) for s in scenes) + " |" for name in backends
    ]
    markdown = "\n".join([header, rule, *rows]) + "\n"
    columns = "l" + "ccc" * len(scenes)
    latex = [
        r"\begin{tabular}{" + columns + "}",
        r"\toprule",
        "Backend & " + " & ".join(rf"\multicolumn{{3}}{{c}}{{{s.capitalize()}}}" for s in scenes) + r" \\",
        " & " + " & ".join([r"IoU $\uparrow$ & view IoU & Latency (s)"] * len(scenes)) + r" \\",
        r"\midrule",
        *[
            f"{_latex(name)} & " + " & ".join(" & ".join(cell(s, name)) for s in scenes) + r" \\"
            for name in backends
        ],
        r"\bottomrule",
        r"\end{tabular}",
    ]
    return markdown, "\n".join(latex) + "\n"


def _latex(text: str) -> str:
    return text.replace("_", r"\_").replace("&", r"\&").replace("%", r"\%")
