"""Rerun recordings of TARIC: trajectory, particle memory, goal ray, camera tiles, traversability.

``RerunLogger(path)`` writes a ``.rrd`` file headless (no viewer needed; ``spawn=True`` also
streams to a freshly spawned viewer). Open it with ``rerun FILE.rrd``. It needs the ``[viz]``
extra (rerun-sdk >= 0.23: the ``set_time(duration=...)`` and ``Scalars`` API).

Entity layout, all 3D entities in the world frame (REP-103, x east, y north, z up):

==================================  ===============================================================
``world``                           static view coordinates, right-handed z up
``world/map``                       ``log_world``: the terrain as a textured ground quad, z = 0
``world/map/objects``               ``log_world``: the world's objects, labelled by name
``world/trajectory``                the base positions logged so far, one line strip
``world/robot``                     ``world_from_base`` as a transform; ``world/robot/body`` a box
``world/guidance/heading``          executable heading D_exec, an arrow from the base (green)
``world/guidance/bearing``          semantic bearing d_cue, an arrow from the base (colour = mode)
``world/guidance/turn_target``      the yaw to rotate to in place, when ``turn_in_place``
``world/guidance/cone``             the memory readout cone (two edges), in memory mode
``world/memory/particles``          particles, coloured by weight (blue = low, red = highest)
``world/memory/mean``               the weighted particle mean p_hat
``world/memory/goal_ray``           back-projected ray through o_t from the capture camera
``world/camera``                    the capture camera: transform + pinhole (optical frame RDF)
``world/camera/image``              the frame (JPEG unless ``jpeg_quality=None``)
``.../image/exploration_tiles``     exploration tiles with scores, top-K cyan, others grey
``.../image/goal_region``           the box the goal pyramid was laid over
``.../image/goal_tiles``            coarse 2x3 tiles with fused scores, the best green if visible
``.../image/focus``                 o_t, when visible
``.../image/sectors``               traversability band: one box per sector, red = traversable,
                                    yellow = not, labelled with the raw score and mu / sigma
``.../image/heading``               the executable heading as an arrow in the image (if in view)
``traversability/sector_mean``      bar chart of mu_i (index 0 = leftmost sector)
``traversability/sector_scores``    bar chart of this frame's raw scores s_i
``plots/visible``                   1 when the goal cue passed the gate, else 0
``plots/mode``                      2 goal, 1 memory, 0 exploration (``status/mode`` as text)
``plots/heading_rad``               executable heading, world yaw (absent when None)
``plots/memory_uncertainty_m2``     c_t, once the memory exists
``plots/perception_ok``             0 when a model call of that result failed
==================================  ===============================================================

Decisions:

* **Time.** One duration timeline (``timeline``, default ``"sim_time"``) in seconds: simulated
  time in the simulator, the message stamps in a bag replay (so there it reads as seconds since
  the Unix epoch). A perception result is logged at its capture stamp.
* **Trajectory.** Every ``log_guidance`` appends the base position and re-logs the whole strip,
  so scrubbing the timeline shows the path driven up to that instant (storage grows with the
  square of the step count: ~12 MB for 1000 steps).
* **Perception entities** hold their latest value until the next result; entities with nothing
  to show this time (goal ray when not visible, heading arrow when there is no heading) are
  cleared, so the viewer never shows a stale one as current.
* **Goal ray length** is the distance from the camera to the memory mean along the ray when the
  memory exists (at least ``ray_length_m / 10``), else ``ray_length_m``.
* **Particle colours** are linear in weight / max weight. A robot-centric (2D ablation) memory
  has no particles: those entities are cleared.
* **Map.** ``log_world`` strides the terrain grid down to at most ``max_map_px`` cells a side
  (nearest cell, no blending) and drapes it as a texture over one quad at z = 0; heights are not
  shown. Objects are points at their positions with their names.
* **Threads.** Each method takes one lock, so the runtime's guidance thread and another thread
  may log to one logger.
"""

from __future__ import annotations

import math
import threading
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

try:
    import rerun as rr
except ImportError as _error:  # pragma: no cover - depends on the installed extras
    raise ImportError(f'Rerun logging needs rerun-sdk: pip install "taric[viz]" ({_error})') from _error

from taric.cues import exploration_cue, fuse_pyramid, pyramid_boxes
from taric.geometry import check_pose, relative_to_camera
from taric.navigator import PerceptionResult, TaricNavigator
from taric.traversability import sector_columns_px
from taric.types import Guidance

if TYPE_CHECKING:
    from taric.sim.world import World

__all__ = ["MIN_RERUN_VERSION", "MODE_CODES", "RerunLogger", "episode_callback", "weight_colours"]

MIN_RERUN_VERSION = (0, 23)
MODE_CODES = {"goal": 2.0, "memory": 1.0, "exploration": 0.0, "oracle": 3.0}
"""``plots/mode`` values."""


def _version(text: str) -> tuple[int, ...]:
    parts = []
    for part in text.split(".")[:2]:
        digits = "".join(c for c in part if c.isdigit())
        parts.append(int(digits) if digits else 0)
    return tuple(parts)


if _version(rr.__version__) < MIN_RERUN_VERSION:  # pragma: no cover - depends on the installed extras
    raise ImportError(
        f"Rerun logging needs rerun-sdk >= {'.'.join(map(str, MIN_RERUN_VERSION))}, "
        f'found {rr.__version__}: pip install -U "taric[viz]"'
    )

_GREEN, _CYAN, _GREY, _WHITE = (40, 220, 60), (0, 220, 255), (170, 170, 170), (255, 255, 255)
_RED, _YELLOW, _ORANGE = (230, 40, 30), (255, 230, 0), (255, 150, 0)
_MODE_COLOURS = {"goal": _GREEN, "memory": (200, 80, 255), "exploration": _CYAN, "oracle": (255, 255, 255)}
_ARROW_M = 5.0
_BODY_HALF_M = (0.3, 0.2, 0.15)


def weight_colours(weights: ArrayLike) -> NDArray[np.uint8]:
    """(M, 3) RGB from particle weights: linear in w / max(w), blue (0) through to red (1)."""
    w = np.asarray(weights, dtype=np.float64)
    top = float(w.max()) if w.size else 0.0
    t = w / top if top > 0.0 else np.zeros_like(w)
    colours = np.stack([255.0 * t, 60.0 * (1.0 - np.abs(2.0 * t - 1.0)), 255.0 * (1.0 - t)], axis=-1)
    return np.round(colours).astype(np.uint8)


def _time(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"t_s must be a real number, actual type: {type(value).__name__}")
    if not math.isfinite(value):
        raise ValueError(f"t_s must be finite, actual value: {value!r}")
    return float(value)


def _flat(yaw_rad: float, length_m: float) -> NDArray[np.float64]:
    return length_m * np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])


class RerunLogger:
    """Writes a TARIC Rerun recording to ``path`` (entity layout and decisions: module docstring).

    ``log_perception`` after each integrated result, ``log_guidance`` at each guidance step,
    ``log_world`` once for a simulated world; ``close()`` (or use it as a context manager)
    finishes the file.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        application_id: str = "taric",
        spawn: bool = False,
        timeline: str = "sim_time",
        jpeg_quality: int | None = 85,
        ray_length_m: float = 50.0,
        max_map_px: int = 1024,
    ) -> None:
        if not isinstance(path, (str, Path)):
            raise TypeError(f"path must be a str or Path, actual type: {type(path).__name__}")
        if not isinstance(application_id, str) or not application_id.strip():
            raise ValueError(f"application_id must be a non-empty str, actual value: {application_id!r}")
        if not isinstance(timeline, str) or not timeline.strip():
            raise ValueError(f"timeline must be a non-empty str, actual value: {timeline!r}")
        if jpeg_quality is not None and not (isinstance(jpeg_quality, int) and 1 <= jpeg_quality <= 100):
            raise ValueError(
                f"jpeg_quality must be an int in [1, 100] or None, actual value: {jpeg_quality!r}"
            )
        if not (math.isfinite(ray_length_m) and ray_length_m > 0.0):
            raise ValueError(f"ray_length_m must be finite and > 0, actual value: {ray_length_m!r}")
        if not (isinstance(max_map_px, int) and max_map_px >= 2):
            raise ValueError(f"max_map_px must be an int >= 2, actual value: {max_map_px!r}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.timeline = timeline
        self.jpeg_quality = jpeg_quality
        self.ray_length_m = float(ray_length_m)
        self.max_map_px = max_map_px
        self._lock = threading.Lock()
        self._trajectory: list[NDArray[np.float64]] = []
        self._closed = False
        self.recording = rr.RecordingStream(application_id, recording_id=uuid.uuid4())
        if spawn:
            self.recording.spawn(connect=False)
            self.recording.set_sinks(rr.FileSink(str(self.path)), rr.GrpcSink())
        else:
            self.recording.save(self.path)
        self._log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._log("world/robot/body", rr.Boxes3D(half_sizes=[_BODY_HALF_M], colors=[_ORANGE]), static=True)

    # -- lifecycle -----------------------------------------------------------------------------

    def close(self) -> None:
        """Flush and close the file (idempotent); logging afterwards raises RuntimeError."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self.recording.flush()
            self.recording.disconnect()

    def __enter__(self) -> RerunLogger:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- public logging ------------------------------------------------------------------------

    def log_guidance(self, t_s: float, world_from_base: ArrayLike, guidance: Guidance | None) -> None:
        """The base pose (trajectory, transform) and the guidance at it: heading and bearing arrows,
        the cone in memory mode, mode / visibility / uncertainty timelines. ``guidance`` None
        (nothing to guide from yet) logs the pose only."""
        t = _time(t_s)
        base = check_pose(world_from_base, "world_from_base")
        if guidance is not None and not isinstance(guidance, Guidance):
            raise TypeError(f"guidance must be a Guidance or None, actual type: {type(guidance).__name__}")
        with self._lock:
            self._begin(t)
            position = base[:3, 3].copy()
            self._trajectory.append(position)
            self._log("world/trajectory", rr.LineStrips3D([np.array(self._trajectory)], colors=[_ORANGE]))
            self._log("world/robot", rr.Transform3D(translation=position, mat3x3=base[:3, :3]))
            if guidance is not None:
                self._log_guidance_arrows(position, guidance)
                self._log_timelines(guidance)

    def log_perception(
        self, t_s: float, result: PerceptionResult, guidance: Guidance, navigator: TaricNavigator
    ) -> None:
        """One integrated perception result: the capture camera and its image with exploration
        tiles, goal tiles, focus pixel, traversability band and heading; the particle memory,
        its mean and the goal ray (``navigator`` is read, never changed)."""
        t = _time(t_s)
        if not isinstance(result, PerceptionResult):
            raise TypeError(f"result must be a PerceptionResult, actual type: {type(result).__name__}")
        if not isinstance(guidance, Guidance):
            raise TypeError(f"guidance must be a Guidance, actual type: {type(guidance).__name__}")
        if not isinstance(navigator, TaricNavigator):
            raise TypeError(f"navigator must be a TaricNavigator, actual type: {type(navigator).__name__}")
        with self._lock:
            self._begin(t)
            self._log_camera(result)
            self._log_tiles(result, guidance, navigator.config.cues.top_k)
            self._log_sectors(result, guidance)
            self._log_image_heading(result, guidance)
            self._log_memory(result, guidance, navigator)

    def log_world(self, world: World) -> None:
        """A simulated world, static: the terrain as a textured ground quad and the named objects."""
        from taric.sim.world import COLOURS, World

        if not isinstance(world, World):
            raise TypeError(f"world must be a World, actual type: {type(world).__name__}")
        rows, cols = world.shape
        step = max(1, math.ceil(max(rows, cols) / self.max_map_px))
        texture = COLOURS[world.terrain[::step, ::step]][::-1]  # image row 0 = north edge
        x0, y0 = world.origin_m
        width_m, height_m = world.size_m
        corners = np.array(
            [
                [x0, y0, 0.0],
                [x0 + width_m, y0, 0.0],
                [x0 + width_m, y0 + height_m, 0.0],
                [x0, y0 + height_m, 0.0],
            ]
        )
        mesh = rr.Mesh3D(
            vertex_positions=corners,
            triangle_indices=[[0, 1, 2], [0, 2, 3]],
            vertex_normals=[[0.0, 0.0, 1.0]] * 4,
            vertex_texcoords=[[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]],
            albedo_texture=np.ascontiguousarray(texture),
        )
        with self._lock:
            self._check_open()
            self._log("world/map", mesh, static=True)
            if world.objects:
                self._log(
                    "world/map/objects",
                    rr.Points3D(
                        [obj.position_m for obj in world.objects],
                        colors=[obj.colour for obj in world.objects],
                        labels=[obj.name for obj in world.objects],
                        radii=[1.0],
                    ),
                    static=True,
                )

    # -- pieces --------------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"RerunLogger({self.path}) is closed")

    def _begin(self, t_s: float) -> None:
        self._check_open()
        self.recording.set_time(self.timeline, duration=t_s)

    def _log(self, entity: str, data: rr.AsComponents, *, static: bool = False) -> None:
        self.recording.log(entity, data, static=static)

    def _clear(self, entity: str) -> None:
        self._log(entity, rr.Clear(recursive=False))

    def _log_guidance_arrows(self, position: NDArray[np.float64], guidance: Guidance) -> None:
        if guidance.heading_rad is None:
            self._clear("world/guidance/heading")
        else:
            heading = rr.Arrows3D(
                origins=[position], vectors=[_flat(guidance.heading_rad, _ARROW_M)], colors=[_GREEN]
            )
            self._log("world/guidance/heading", heading)
        if guidance.bearing_rad is None:
            self._clear("world/guidance/bearing")
        else:
            bearing = rr.Arrows3D(
                origins=[position],
                vectors=[_flat(guidance.bearing_rad, 0.6 * _ARROW_M)],
                colors=[_MODE_COLOURS[guidance.mode]],
                labels=[guidance.mode],
            )
            self._log("world/guidance/bearing", bearing)
        if guidance.turn_in_place and guidance.turn_target_rad is not None:
            target = rr.Arrows3D(
                origins=[position],
                vectors=[_flat(guidance.turn_target_rad, 0.8 * _ARROW_M)],
                colors=[_YELLOW],
            )
            self._log("world/guidance/turn_target", target)
        else:
            self._clear("world/guidance/turn_target")
        if (
            guidance.mode == "memory"
            and guidance.cone_half_angle_rad is not None
            and guidance.bearing_rad is not None
        ):
            edges = [
                [
                    position,
                    position + _flat(guidance.bearing_rad + side * guidance.cone_half_angle_rad, _ARROW_M),
                ]
                for side in (-1.0, 1.0)
            ]
            self._log("world/guidance/cone", rr.LineStrips3D(edges, colors=[_MODE_COLOURS["memory"]]))
        else:
            self._clear("world/guidance/cone")

    def _log_timelines(self, guidance: Guidance) -> None:
        self._log("plots/visible", rr.Scalars(float(guidance.visible)))
        self._log("plots/mode", rr.Scalars(MODE_CODES[guidance.mode]))
        self._log("plots/perception_ok", rr.Scalars(float(guidance.perception_ok)))
        self._log("status/mode", rr.TextLog(f"{guidance.mode} (visible: {guidance.visible})", level="INFO"))
        if guidance.heading_rad is not None:
            self._log("plots/heading_rad", rr.Scalars(guidance.heading_rad))
        if guidance.memory_uncertainty is not None:
            self._log("plots/memory_uncertainty_m2", rr.Scalars(guidance.memory_uncertainty))

    def _log_camera(self, result: PerceptionResult) -> None:
        obs = result.obs
        camera, world_from_cam = obs.camera, obs.world_from_cam
        self._log(
            "world/camera", rr.Transform3D(translation=world_from_cam[:3, 3], mat3x3=world_from_cam[:3, :3])
        )
        intrinsics = [[camera.fx, 0.0, camera.cx], [0.0, camera.fy, camera.cy], [0.0, 0.0, 1.0]]
        pinhole = rr.Pinhole(
            image_from_camera=intrinsics,
            resolution=[camera.width, camera.height],
            camera_xyz=rr.ViewCoordinates.RDF,
            image_plane_distance=1.0,
        )
        self._log("world/camera/image", pinhole)
        image = rr.Image(np.ascontiguousarray(obs.rgb))
        self._log(
            "world/camera/image", image if self.jpeg_quality is None else image.compress(self.jpeg_quality)
        )

    def _log_tiles(self, result: PerceptionResult, guidance: Guidance, top_k: int) -> None:
        root = "world/camera/image"
        if result.exploration_boxes is not None and result.exploration_scores is not None:
            top = set(
                exploration_cue(
                    result.exploration_scores, result.exploration_boxes, top_k
                ).top_indices.tolist()
            )
            colours = [_CYAN if i in top else _GREY for i in range(len(result.exploration_boxes))]
            tiles = rr.Boxes2D(
                array=result.exploration_boxes,
                array_format=rr.Box2DFormat.XYXY,
                colors=colours,
                labels=[f"{s:.2f}" for s in result.exploration_scores],
            )
            self._log(f"{root}/exploration_tiles", tiles)
        else:
            self._clear(f"{root}/exploration_tiles")
        self._log(
            f"{root}/goal_region",
            rr.Boxes2D(array=[result.region], array_format=rr.Box2DFormat.XYXY, colors=[_WHITE]),
        )
        if result.pyramid_scores is not None:
            fused = fuse_pyramid(*result.pyramid_scores).ravel()
            best = int(np.argmax(fused))
            colours = [_GREEN if i == best and guidance.visible else _WHITE for i in range(len(fused))]
            tiles = rr.Boxes2D(
                array=pyramid_boxes(result.region)[0],
                array_format=rr.Box2DFormat.XYXY,
                colors=colours,
                labels=[f"{s:.2f}" for s in fused],
            )
            self._log(f"{root}/goal_tiles", tiles)
        else:
            self._clear(f"{root}/goal_tiles")
        if guidance.focus_px is not None:
            self._log(f"{root}/focus", rr.Points2D([guidance.focus_px], colors=[_GREEN], radii=[6.0]))
        else:
            self._clear(f"{root}/focus")

    def _log_sectors(self, result: PerceptionResult, guidance: Guidance) -> None:
        camera = result.obs.camera
        n = len(guidance.traversable)
        columns = sector_columns_px(camera, n)
        band_top = 0.9 * camera.height
        boxes = [[u0, band_top, u1, float(camera.height)] for u0, u1 in columns]
        scores = result.sector_scores
        raw = ["-"] * n if scores is None else [f"{s:.2f}" for s in scores]
        labels = [f"{raw[i]} ({guidance.sector_mean[i]:.2f}/{guidance.sector_std[i]:.2f})" for i in range(n)]
        colours = [_RED if ok else _YELLOW for ok in guidance.traversable]
        sectors = rr.Boxes2D(array=boxes, array_format=rr.Box2DFormat.XYXY, colors=colours, labels=labels)
        self._log("world/camera/image/sectors", sectors)
        self._log(
            "traversability/sector_mean", rr.BarChart(np.asarray(guidance.sector_mean, dtype=np.float64))
        )
        if scores is not None:
            self._log("traversability/sector_scores", rr.BarChart(np.asarray(scores, dtype=np.float64)))
        else:
            self._clear("traversability/sector_scores")

    def _log_image_heading(self, result: PerceptionResult, guidance: Guidance) -> None:
        """The executable heading drawn in the capture image, when it lies in the field of view."""
        camera, entity = result.obs.camera, "world/camera/image/heading"
        if guidance.heading_rad is None:
            self._clear(entity)
            return
        rel = relative_to_camera(guidance.heading_rad, result.obs.world_from_cam)
        if abs(rel) > camera.hfov_rad / 2.0:
            self._clear(entity)
            return
        u = float(camera.column_of_relative_angle(rel))
        origin = [camera.cx, 0.9 * camera.height]
        vector = [u - camera.cx, camera.cy - 0.9 * camera.height]
        self._log(entity, rr.Arrows2D(origins=[origin], vectors=[vector], colors=[_GREEN], radii=[3.0]))

    def _log_memory(self, result: PerceptionResult, guidance: Guidance, navigator: TaricNavigator) -> None:
        memory = navigator.memory
        particles = getattr(memory, "particles", None)
        weights = getattr(memory, "weights", None)
        if particles is not None and weights is not None:
            self._log(
                "world/memory/particles",
                rr.Points3D(particles, colors=weight_colours(weights), radii=[0.15]),
            )
        else:
            self._clear("world/memory/particles")
        mean = memory.mean
        if mean is not None:
            self._log(
                "world/memory/mean", rr.Points3D([mean], colors=[_WHITE], radii=[0.5], labels=["p_hat"])
            )
        else:
            self._clear("world/memory/mean")
        if guidance.focus_px is None:
            self._clear("world/memory/goal_ray")
            return
        world_from_cam = result.obs.world_from_cam
        origin = world_from_cam[:3, 3]
        direction = world_from_cam[:3, :3] @ result.obs.camera.pixel_to_ray(guidance.focus_px)
        length = self.ray_length_m
        if mean is not None:
            length = max(0.1 * self.ray_length_m, float(np.dot(mean - origin, direction)))
        ray = rr.LineStrips3D([[origin, origin + length * direction]], colors=[_GREEN])
        self._log("world/memory/goal_ray", ray)


def episode_callback(
    logger: RerunLogger, navigator: TaricNavigator
) -> Callable[[PerceptionResult, Guidance], None]:
    """An ``on_update(result, guidance)`` for ``taric.sim.episode.run_episode`` (or
    ``TaricRuntime(on_update=...)``): logs each integrated result at its capture stamp, and the
    guidance at the capture base pose (the pose ``update`` read it out at)."""
    if not isinstance(logger, RerunLogger):
        raise TypeError(f"logger must be a RerunLogger, actual type: {type(logger).__name__}")
    if not isinstance(navigator, TaricNavigator):
        raise TypeError(f"navigator must be a TaricNavigator, actual type: {type(navigator).__name__}")

    def on_update(result: PerceptionResult, guidance: Guidance) -> None:
        stamp_s = result.obs.stamp_s
        logger.log_perception(stamp_s, result, guidance, navigator)
        logger.log_guidance(stamp_s, result.obs.world_from_base, guidance)

    return on_update
