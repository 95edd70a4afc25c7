"""Offline replay of a ROS 1 or ROS 2 bag (sqlite3 or MCAP) through the navigator: ``taric replay``.

``replay_bag`` reads the bag with rosbags (extra ``[bags]``): ``sensor_msgs/Image`` (rgb8, bgr8,
mono8, rgba8, bgra8) or ``sensor_msgs/CompressedImage`` (jpeg, png), ``sensor_msgs/CameraInfo``
and ``nav_msgs/Odometry``, plus ``/tf_static`` for the camera mounting. It runs ``perceive`` +
``update`` synchronously with any ``Perception`` backend, in bag time, and writes a per-step CSV
of guidance (``DIR/replay.csv``), a summary (``DIR/replay.json``) and a Rerun recording.

Decisions (documented here and in the README):

* **Clock.** Every time is a message's ``header.stamp`` (``stamps="header"``, default: the
  capture time the poses belong to), or the bag's receive time (``stamps="bag"``, for drivers
  that leave stamps at zero; a zero header stamp raises and says so). Messages are read in bag
  order (rosbags' ``AnyReader`` merges ROS 1 and ROS 2 storages by receive time).
* **Odometry** goes into an ``OdometryBuffer``; an odometry message older than the newest one is
  skipped (counted). Poses are interpolated at a stamp, never extrapolated (``odom_tolerance_s``
  at the ends).
* **Frames.** A frame is taken every ``perception_period_s`` (2.8 s, the paper's VLM period)
  of bag time: the first image whose stamp is at least that long after the previous perceived
  one. It waits until odometry at or past its stamp was read, so its capture pose is
  interpolated, not guessed, then ``perceive`` + ``update`` run on it with that pose.
* **No odometry for an image** (the image precedes the first odometry, or lies in a gap longer
  than the tolerance): the image is skipped and counted, and the next image is eligible at once.
  If *no* image could be posed, replay raises a ValueError giving the stamp spans of both
  topics (an empty topic raises too). Images before the first CameraInfo are skipped likewise.
* **Guidance** runs every ``guidance_period_s`` (1 s) of bag time from the first integrated
  frame on (ticks at t_first + k period, the first at the frame itself), at the odometry pose
  interpolated at the tick, once odometry has reached it; one CSV row per tick. Rows therefore
  span from the first perceived frame to the last odometry stamp.
* **Camera mounting** ``base_from_cam`` (the optical frame in the base): from ``base_from_cam``
  (the CLI's ``--camera-xyz`` / ``--camera-rpy`` of the camera *body* frame, x forward, z up);
  else from ``/tf_static``, the chain between the odometry's ``child_frame_id`` and the image's
  ``header.frame_id`` (an image frame with a vertical z axis is a body frame and gets the optical
  rotation, with a warning); else, with a warning, the camera at the base origin looking forward
  with the REP-103 optical rotation. A ``/tf_static`` without that chain warns and uses the same
  default.
* **Rerun**: ``rerun=None`` writes ``DIR/replay.rrd`` when rerun-sdk is installed, else warns
  and writes none; a path writes there and raises ImportError without rerun-sdk; False writes
  none. The recording's timeline is ``bag_time`` (the message stamps, seconds since the epoch):
  perception at each frame's capture stamp, guidance at each tick.
* **Skipped images** (no odometry at their stamp, or before the first CameraInfo) are counted in
  ``ReplayResult.counts`` and ``replay.json``, and reported in one warning at the end.
* **Errors**: a missing topic raises ValueError listing the bag's topics and types; a topic of
  the wrong type, an unsupported image encoding or compressed format raise ValueError naming it.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from taric.config import TaricConfig
from taric.geometry import PinholeCamera, check_pose, yaw_of
from taric.navigator import TaricNavigator
from taric.perception.base import Perception
from taric.ros2.convert import (
    OdometrySample,
    TransformTree,
    camera_extrinsic,
    camera_for_image,
    camera_info_to_camera,
    compressed_image_to_rgb,
    ensure_optical,
    image_to_rgb,
    normalize_frame,
    odometry_to_pose,
    stamp_to_ns,
)
from taric.types import Guidance, Observation

__all__ = ["CSV_COLUMNS", "ReplayConfig", "ReplayResult", "main", "register", "replay_bag"]

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
TF_TYPE = "tf2_msgs/msg/TFMessage"
_EPS_S = 1e-6

#: One row per guidance tick; empty cells for None.
CSV_COLUMNS: tuple[str, ...] = (
    "stamp_s",
    "x_m",
    "y_m",
    "z_m",
    "yaw_rad",
    "mode",
    "visible",
    "bearing_rad",
    "heading_rad",
    "turn_in_place",
    "turn_target_rad",
    "memory_x_m",
    "memory_y_m",
    "memory_z_m",
    "memory_uncertainty_m2",
    "cone_half_angle_rad",
    "traversable_sectors",
    "perception_stamp_s",
    "perception_ok",
    "stop",
)


@dataclass(frozen=True, kw_only=True, eq=False)
class ReplayConfig:
    """What to read from the bag and how to schedule the navigator (decisions: module docstring)."""

    image_topic: str
    camera_info_topic: str
    odom_topic: str
    instruction: str
    perception_period_s: float = 2.8
    """Bag time between perceived frames (the paper's VLM period)."""
    guidance_period_s: float = 1.0
    """Bag time between guidance rows."""
    base_from_cam: NDArray[np.float64] | None = None
    """Camera optical frame in the base; None: from ``tf_static_topic`` or the default."""
    tf_static_topic: str = "/tf_static"
    intrinsics: Literal["k", "p"] = "k"
    """``"k"``: raw image (K); ``"p"``: rectified image (P)."""
    stamps: Literal["header", "bag"] = "header"
    odom_tolerance_s: float = 0.1
    """How far outside the odometry span an image or tick may lie and take the nearest pose."""
    seed: int = 0
    """Seed of the navigator's generator."""

    def __post_init__(self) -> None:
        for name in ("image_topic", "camera_info_topic", "odom_topic"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ValueError(f"{name} must be a non-empty str, actual value: {getattr(self, name)!r}")
        if not isinstance(self.instruction, str) or not self.instruction.strip():
            raise ValueError(f"instruction must be a non-empty str, actual value: {self.instruction!r}")
        for name in ("perception_period_s", "guidance_period_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, actual value: {value!r}")
        if not (math.isfinite(self.odom_tolerance_s) and self.odom_tolerance_s >= 0):
            raise ValueError(f"odom_tolerance_s must be >= 0, actual value: {self.odom_tolerance_s!r}")
        if self.stamps not in ("header", "bag"):
            raise ValueError(f"stamps must be 'header' or 'bag', actual value: {self.stamps!r}")
        if self.intrinsics not in ("k", "p"):
            raise ValueError(f"intrinsics must be 'k' or 'p', actual value: {self.intrinsics!r}")
        if self.base_from_cam is not None:
            object.__setattr__(self, "base_from_cam", check_pose(self.base_from_cam, "base_from_cam"))


@dataclass(kw_only=True, eq=False)
class ReplayResult:
    """What a replay did and wrote."""

    csv_path: Path
    json_path: Path
    rrd_path: Path | None
    rows: list[dict[str, Any]]
    counts: dict[str, int]
    """images, images_perceived, images_skipped_no_odometry, images_skipped_no_camera_info,
    odometry, odometry_out_of_order, camera_info, guidance_steps."""
    camera_source: str = ""
    """Where ``base_from_cam`` came from: "flags", "tf_static" or "default"."""
    base_from_cam: NDArray[np.float64] | None = None
    camera: PinholeCamera | None = None
    navigator_stats: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> str:
        """A few lines for the terminal."""
        c = self.counts
        modes = ", ".join(f"{k} {v}" for k, v in sorted(self.navigator_stats.get("modes", {}).items()))
        lines = [
            f"replayed {c['images']} images, perceived {c['images_perceived']} "
            f"(skipped: {c['images_skipped_no_odometry']} without odometry, "
            f"{c['images_skipped_no_camera_info']} before camera_info); {c['odometry']} odometry messages",
            f"{c['guidance_steps']} guidance steps; modes of the perception updates: {modes or 'none'}; "
            f"perception failures {sum(self.navigator_stats.get('failures', {}).values())}",
            f"camera mounting from {self.camera_source}",
            f"wrote {self.csv_path}" + (f" and {self.rrd_path}" if self.rrd_path else ""),
        ]
        return "\n".join(lines)


# -- reading the bag -----------------------------------------------------------------------------


def _require_rosbags() -> Any:
    try:
        import rosbags.highlevel
    except ImportError as error:  # pragma: no cover - rosbags is installed in the dev environment
        raise ImportError('bag replay needs rosbags: pip install "taric[bags]"') from error
    return rosbags.highlevel


def _find_topic(topics: dict[str, Any], name: str, role: str, expected: Sequence[str]) -> str:
    """The bag's spelling of topic ``name`` (with or without the leading "/"), type-checked."""
    candidates = [name, "/" + name.lstrip("/"), name.lstrip("/")]
    found = next((c for c in candidates if c in topics), None)
    if found is None:
        listing = ", ".join(f"{t} ({info.msgtype})" for t, info in sorted(topics.items())) or "none"
        raise ValueError(f"{role} topic {name!r} is not in the bag; topics in the bag: {listing}")
    msgtype = topics[found].msgtype
    if msgtype not in expected:
        raise ValueError(f"{role} topic {found!r} has type {msgtype}, expected {' or '.join(expected)}")
    return found


class _RerunSink:
    """RerunLogger when wanted and available (decisions: module docstring), else a no-op."""

    def __init__(self, rerun: bool | str | Path | None, out_dir: Path) -> None:
        self.logger = None
        self.path: Path | None = None
        if rerun is False:
            return
        path = out_dir / "replay.rrd" if rerun is None or rerun is True else Path(rerun)
        try:
            from taric.viz.rerun_log import RerunLogger

            self.logger = RerunLogger(path, application_id="taric-replay", timeline="bag_time")
        except ImportError as error:
            if rerun is not None and rerun is not True:
                raise ImportError(
                    f'--rerun {path} needs rerun-sdk: pip install "taric[viz]" ({error})'
                ) from error
            warnings.warn(
                f'rerun-sdk is not available ({error}); no Rerun recording (pip install "taric[viz]")',
                UserWarning,
                stacklevel=3,
            )
            return
        self.path = path

    def perception(self, t_s: float, result: Any, guidance: Guidance, navigator: TaricNavigator) -> None:
        if self.logger is not None:
            self.logger.log_perception(t_s, result, guidance, navigator)

    def guidance(self, t_s: float, world_from_base: NDArray[np.float64], guidance: Guidance) -> None:
        if self.logger is not None:
            self.logger.log_guidance(t_s, world_from_base, guidance)

    def close(self) -> None:
        if self.logger is not None:
            self.logger.close()


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return int(bool(value))
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.9g}"
    return value


def _row(stamp_s: float, world_from_base: NDArray[np.float64], guidance: Guidance) -> dict[str, Any]:
    mean = guidance.memory_mean
    return {
        "stamp_s": f"{stamp_s:.6f}",
        "x_m": _cell(world_from_base[0, 3]),
        "y_m": _cell(world_from_base[1, 3]),
        "z_m": _cell(world_from_base[2, 3]),
        "yaw_rad": _cell(yaw_of(world_from_base)),
        "mode": guidance.mode,
        "visible": _cell(guidance.visible),
        "bearing_rad": _cell(guidance.bearing_rad),
        "heading_rad": _cell(guidance.heading_rad),
        "turn_in_place": _cell(guidance.turn_in_place),
        "turn_target_rad": _cell(guidance.turn_target_rad),
        "memory_x_m": _cell(None if mean is None else mean[0]),
        "memory_y_m": _cell(None if mean is None else mean[1]),
        "memory_z_m": _cell(None if mean is None else mean[2]),
        "memory_uncertainty_m2": _cell(guidance.memory_uncertainty),
        "cone_half_angle_rad": _cell(guidance.cone_half_angle_rad),
        "traversable_sectors": int(np.count_nonzero(guidance.traversable)),
        "perception_stamp_s": f"{guidance.stamp_s:.6f}",
        "perception_ok": _cell(guidance.perception_ok),
        "stop": _cell(guidance.stop),
    }


@dataclass
class _Pending:
    msg: Any
    msgtype: str
    stamp_s: float


class _Replayer:
    """The event loop of one replay (module docstring); ``run`` returns the result."""

    def __init__(
        self,
        reader: Any,
        topics: dict[str, str],
        perception: Perception,
        config: ReplayConfig,
        taric_config: TaricConfig,
        sink: _RerunSink,
        tree: TransformTree,
    ) -> None:
        from taric.runtime.odometry import OdometryBuffer

        self.reader, self.topics, self.perception, self.config = reader, topics, perception, config
        self.taric_config, self.sink, self.tree = taric_config, sink, tree
        self.odometry = OdometryBuffer(max_age_s=max(30.0, 4.0 * config.perception_period_s))
        self.counts = dict.fromkeys(
            (
                "images",
                "images_perceived",
                "images_skipped_no_odometry",
                "images_skipped_no_camera_info",
                "odometry",
                "odometry_out_of_order",
                "camera_info",
                "guidance_steps",
            ),
            0,
        )
        self.camera: PinholeCamera | None = None
        self.navigator: TaricNavigator | None = None
        self.base_from_cam: NDArray[np.float64] | None = config.base_from_cam
        self.camera_source = "flags" if config.base_from_cam is not None else ""
        self.first_odometry: OdometrySample | None = None
        self.pending: _Pending | None = None
        self.last_perceived_s: float | None = None
        self.next_tick_s: float | None = None
        self.rows: list[dict[str, Any]] = []
        self.image_span = [math.inf, -math.inf]
        self.odometry_span = [math.inf, -math.inf]

    def stamp_s(self, msg: Any, bag_ns: int, topic: str) -> float:
        if self.config.stamps == "bag":
            return bag_ns * 1e-9
        ns = stamp_to_ns(msg.header.stamp)
        if ns == 0:
            raise ValueError(
                f"a message on {topic!r} has a zero header stamp; replay with stamps='bag' (--stamps bag)"
            )
        return ns * 1e-9

    def run(self) -> None:
        wanted = set(self.topics[k] for k in ("image", "camera_info", "odom"))
        connections = [c for c in self.reader.connections if c.topic in wanted]
        for connection, bag_ns, raw in self.reader.messages(connections=connections):
            msg = self.reader.deserialize(raw, connection.msgtype)
            if connection.topic == self.topics["odom"]:
                self.on_odometry(msg, bag_ns)
            elif connection.topic == self.topics["camera_info"]:
                self.on_camera_info(msg)
            else:
                self.on_image(msg, connection.msgtype, bag_ns)
        if self.pending is not None:  # the bag ended: pose it with what odometry there is
            pending, self.pending = self.pending, None
            self.perceive(pending)
        self.check_outcome()

    # -- events -----------------------------------------------------------------------------

    def on_odometry(self, msg: Any, bag_ns: int) -> None:
        sample = odometry_to_pose(msg)
        stamp = self.stamp_s(msg, bag_ns, self.topics["odom"])
        self.counts["odometry"] += 1
        latest = self.odometry.latest()
        if latest is not None and stamp < latest[0]:
            self.counts["odometry_out_of_order"] += 1
            return
        self.first_odometry = self.first_odometry or sample
        self.odometry.add(stamp, sample.world_from_base)
        self.odometry_span = [min(self.odometry_span[0], stamp), max(self.odometry_span[1], stamp)]
        self.advance(stamp)

    def on_camera_info(self, msg: Any) -> None:
        self.counts["camera_info"] += 1
        if self.camera is None:
            self.camera = camera_info_to_camera(msg, intrinsics=self.config.intrinsics)

    def on_image(self, msg: Any, msgtype: str, bag_ns: int) -> None:
        stamp = self.stamp_s(msg, bag_ns, self.topics["image"])
        self.counts["images"] += 1
        self.image_span = [min(self.image_span[0], stamp), max(self.image_span[1], stamp)]
        if self.pending is not None:
            return
        if (
            self.last_perceived_s is None
            or stamp >= self.last_perceived_s + self.config.perception_period_s - _EPS_S
        ):
            self.pending = _Pending(msg, msgtype, stamp)
            latest = self.odometry.latest()
            if latest is not None and latest[0] >= stamp:  # odometry already covers it
                self.advance(latest[0])

    def advance(self, now_s: float) -> None:
        """Run the pending frame and the guidance ticks that odometry up to ``now_s`` allows, in
        time order (a frame before a tick at the same stamp)."""
        while True:
            pending, next_tick_s = self.pending, self.next_tick_s
            due_tick_s = next_tick_s if next_tick_s is not None and next_tick_s <= now_s + _EPS_S else None
            if (
                pending is not None
                and pending.stamp_s <= now_s
                and (due_tick_s is None or pending.stamp_s <= due_tick_s)
            ):
                self.pending = None
                self.perceive(pending)
            elif due_tick_s is not None:
                self.tick(due_tick_s)
                self.next_tick_s = due_tick_s + self.config.guidance_period_s
            else:
                return

    # -- steps ------------------------------------------------------------------------------

    def decode(self, pending: _Pending) -> NDArray[np.uint8]:
        if pending.msgtype.endswith("CompressedImage"):
            return compressed_image_to_rgb(pending.msg)
        return image_to_rgb(pending.msg)

    def perceive(self, pending: _Pending) -> None:
        world_from_base = self.odometry.lookup(pending.stamp_s, self.config.odom_tolerance_s)
        if world_from_base is None:
            self.counts["images_skipped_no_odometry"] += 1
            return
        if self.camera is None:
            self.counts["images_skipped_no_camera_info"] += 1
            return
        rgb = self.decode(pending)
        camera = camera_for_image(self.camera, rgb.shape[1], rgb.shape[0])
        navigator = self.navigator or self.start(camera, normalize_frame(pending.msg.header.frame_id))
        assert self.base_from_cam is not None  # from the flags, or resolved by start()
        if camera != navigator.camera:
            raise ValueError(
                f"image size changed during the bag: {rgb.shape[1]}x{rgb.shape[0]} at "
                f"{pending.stamp_s:.3f} s, the first was {navigator.camera.width}x{navigator.camera.height}"
            )
        obs = Observation(
            rgb=rgb,
            stamp_s=pending.stamp_s,
            camera=camera,
            world_from_cam=world_from_base @ self.base_from_cam,
            world_from_base=world_from_base,
        )
        result = navigator.perceive(obs)
        guidance = navigator.update(result)
        self.counts["images_perceived"] += 1
        self.last_perceived_s = pending.stamp_s
        self.sink.perception(pending.stamp_s, result, guidance, navigator)
        if self.next_tick_s is None:
            self.next_tick_s = pending.stamp_s

    def tick(self, t_s: float) -> None:
        world_from_base = self.odometry.lookup(t_s, self.config.odom_tolerance_s)
        if world_from_base is None:  # an odometry gap: nothing to read out at
            return
        assert self.navigator is not None  # ticks begin at the first perceived frame
        guidance = self.navigator.guide(world_from_base)
        self.rows.append(_row(t_s, world_from_base, guidance))
        self.counts["guidance_steps"] += 1
        self.sink.guidance(t_s, world_from_base, guidance)

    def start(self, camera: PinholeCamera, image_frame: str) -> TaricNavigator:
        """The navigator, on the first frame that can be perceived (the camera is known then)."""
        if self.base_from_cam is None:
            self.base_from_cam, self.camera_source = self.resolve_mount(image_frame)
        rng = np.random.default_rng(self.config.seed)
        self.navigator = TaricNavigator(self.taric_config, self.perception, camera, rng)
        self.navigator.reset(self.config.instruction)
        return self.navigator

    def resolve_mount(self, image_frame: str) -> tuple[NDArray[np.float64], str]:
        base_frame = self.first_odometry.child_frame_id if self.first_odometry else ""
        default_note = (
            "assuming the camera at the base origin looking forward (REP-103 optical rotation); "
            "give --camera-xyz/--camera-rpy to set it"
        )
        if self.tree.frames:
            try:
                base_from_frame = self.tree.lookup(base_frame, image_frame)
            except ValueError as error:
                warnings.warn(f"{error}; {default_note}", UserWarning, stacklevel=2)
            else:
                return ensure_optical(base_from_frame, image_frame)[0], "tf_static"
        else:
            warnings.warn(
                "no camera mounting: no --camera-xyz/--camera-rpy and no "
                f"{self.config.tf_static_topic} in the bag; {default_note}",
                UserWarning,
                stacklevel=2,
            )
        return camera_extrinsic(), "default"

    def check_outcome(self) -> None:
        topics = self.topics
        if self.counts["images"] == 0:
            raise ValueError(f"image topic {topics['image']!r} has no messages")
        if self.counts["odometry"] == 0:
            raise ValueError(f"odometry topic {topics['odom']!r} has no messages")
        if self.counts["camera_info"] == 0:
            raise ValueError(f"camera_info topic {topics['camera_info']!r} has no messages")
        if self.counts["images_perceived"] == 0:
            raise ValueError(
                f"no image on {topics['image']!r} has odometry at its stamp: images span "
                f"[{self.image_span[0]:.3f}, {self.image_span[1]:.3f}] s, odometry on {topics['odom']!r} "
                f"spans [{self.odometry_span[0]:.3f}, {self.odometry_span[1]:.3f}] s "
                f"({self.config.stamps} stamps, tolerance {self.config.odom_tolerance_s} s); "
                "odometry must start before the images"
                + (
                    f"; {self.counts['images_skipped_no_camera_info']} images came before any camera_info"
                    if self.counts["images_skipped_no_camera_info"]
                    else ""
                )
            )
        for key, why in (
            ("images_skipped_no_odometry", "had no odometry at its stamp"),
            ("images_skipped_no_camera_info", "came before the first camera_info"),
        ):
            if self.counts[key]:
                warnings.warn(
                    f"{self.counts[key]} image{'s' if self.counts[key] != 1 else ''} {why}, skipped "
                    f"({self.counts['images_perceived']} perceived)",
                    UserWarning,
                    stacklevel=4,
                )


def replay_bag(
    bag: str | Path,
    perception: Perception,
    config: ReplayConfig,
    *,
    out_dir: str | Path,
    taric_config: TaricConfig | None = None,
    rerun: bool | str | Path | None = None,
) -> ReplayResult:
    """Replay a ROS 1 bag (a ``.bag`` file) or a ROS 2 bag (its folder, or a ``.db3`` / ``.mcap``
    file) through a ``TaricNavigator`` with ``perception``; writes ``out_dir/replay.csv`` (one row
    per guidance step, ``CSV_COLUMNS``), ``out_dir/replay.json`` and a Rerun recording (``rerun``:
    module docstring). Raises ValueError for a missing or mistyped topic, an unsupported image
    encoding, or a bag where no image has odometry at its stamp."""
    if not isinstance(perception, Perception):
        raise TypeError(f"perception must be a Perception, actual type: {type(perception).__name__}")
    if not isinstance(config, ReplayConfig):
        raise TypeError(f"config must be a ReplayConfig, actual type: {type(config).__name__}")
    taric_config = TaricConfig() if taric_config is None else taric_config
    highlevel = _require_rosbags()
    from rosbags.typesys import Stores, get_typestore

    bag_path = Path(bag)
    if not bag_path.exists():
        raise FileNotFoundError(f"bag {str(bag_path)!r} does not exist")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    try:
        reader = highlevel.AnyReader([bag_path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except highlevel.AnyReaderError as error:
        raise ValueError(f"cannot read bag {str(bag_path)!r}: {error}") from error
    try:
        available = {name: info for name, info in reader.topics.items()}
        topics = {
            "image": _find_topic(available, config.image_topic, "image", IMAGE_TYPES),
            "camera_info": _find_topic(
                available, config.camera_info_topic, "camera_info", (CAMERA_INFO_TYPE,)
            ),
            "odom": _find_topic(available, config.odom_topic, "odometry", (ODOMETRY_TYPE,)),
        }
        tree = TransformTree()
        if config.base_from_cam is None:
            tf_topic = next(
                (
                    t
                    for t in (config.tf_static_topic, "/" + config.tf_static_topic.lstrip("/"))
                    if t in available
                ),
                None,
            )
            if tf_topic is not None and available[tf_topic].msgtype == TF_TYPE:
                tf_connections = [c for c in reader.connections if c.topic == tf_topic]
                for connection, _, raw in reader.messages(connections=tf_connections):
                    tree.add_message(reader.deserialize(raw, connection.msgtype))
        sink = _RerunSink(rerun, out)
        try:
            replayer = _Replayer(reader, topics, perception, config, taric_config, sink, tree)
            replayer.run()
        finally:
            sink.close()
    finally:
        reader.close()
    return _write(out, replayer, sink)


def _write(out: Path, replayer: _Replayer, sink: _RerunSink) -> ReplayResult:
    csv_path, json_path = out / "replay.csv", out / "replay.json"
    with csv_path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(replayer.rows)
    navigator, base_from_cam = replayer.navigator, replayer.base_from_cam
    # run() raised unless a frame was perceived, which started the navigator and set the mounting
    assert navigator is not None and base_from_cam is not None
    stats = navigator.stats
    navigator_stats = {
        "steps": stats.steps,
        "visible_steps": stats.visible_steps,
        "failures": dict(stats.failures),
        "modes": dict(stats.modes),
    }
    result = ReplayResult(
        csv_path=csv_path,
        json_path=json_path,
        rrd_path=sink.path,
        rows=replayer.rows,
        counts=dict(replayer.counts),
        camera_source=replayer.camera_source,
        base_from_cam=base_from_cam,
        camera=navigator.camera,
        navigator_stats=navigator_stats,
    )
    summary = {
        "counts": result.counts,
        "navigator": navigator_stats,
        "camera_source": result.camera_source,
        "base_from_cam": base_from_cam.round(9).tolist(),
        "camera": vars(result.camera) if result.camera else None,
        "phrases": vars(navigator.phrases) if navigator.phrases else None,
        "config": {k: v for k, v in vars(replayer.config).items() if k not in ("base_from_cam",)},
        "rrd": None if sink.path is None else str(sink.path),
    }
    json_path.write_text(json.dumps(summary, indent=2, default=str))
    return result


# -- command line ------------------------------------------------------------------------------


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    from taric.config import ABLATIONS, PLATFORM_TAU_TRAV
    from taric.perception.spec import add_vlm_flags

    parser.add_argument("bag", help="a ROS 1 .bag file, or a ROS 2 bag folder (sqlite3 or MCAP)")
    parser.add_argument("--image-topic", required=True, help="sensor_msgs/Image or CompressedImage")
    parser.add_argument("--camera-info-topic", required=True, help="sensor_msgs/CameraInfo of the image")
    parser.add_argument("--odom-topic", required=True, help="nav_msgs/Odometry (its frame is the world)")
    parser.add_argument("--instruction", required=True, help="the navigation instruction")
    parser.add_argument("--out", required=True, help="folder for replay.csv, replay.json and replay.rrd")
    parser.add_argument(
        "--camera-xyz", type=float, nargs=3, metavar=("X", "Y", "Z"),
        help="camera body frame position in the base frame, m (default: from /tf_static)",
    )  # fmt: skip
    parser.add_argument(
        "--camera-rpy", type=float, nargs=3, metavar=("ROLL", "PITCH", "YAW"),
        help="camera body frame (x forward, z up) orientation in the base, rad; 0 0 0 looks forward",
    )  # fmt: skip
    parser.add_argument(
        "--tf-static-topic", default="/tf_static", help="static transforms (default /tf_static)"
    )
    parser.add_argument(
        "--intrinsics", choices=("k", "p"), default="k", help="k: K of a raw image; p: P of a rectified image"
    )
    parser.add_argument(
        "--stamps",
        choices=("header", "bag"),
        default="header",
        help="message header stamps or bag receive time",
    )
    parser.add_argument(
        "--perception-period-s", type=float, default=2.8, help="bag time between perceived frames"
    )
    parser.add_argument("--guidance-period-s", type=float, default=1.0, help="bag time between guidance rows")
    parser.add_argument(
        "--odom-tolerance-s", type=float, default=0.1, help="pose look-up tolerance at the ends"
    )
    parser.add_argument("--platform", choices=sorted(PLATFORM_TAU_TRAV), default="scout_mini")
    parser.add_argument("--ablation", choices=ABLATIONS, default="full")
    parser.add_argument("--seed", type=int, default=0, help="seed of the navigator's generator")
    rerun = parser.add_mutually_exclusive_group()
    rerun.add_argument(
        "--rerun", metavar="FILE", help="Rerun recording path (default: OUT/replay.rrd if rerun-sdk)"
    )
    rerun.add_argument("--no-rerun", action="store_true", help="write no Rerun recording")
    add_vlm_flags(parser, required=True)


def config_from_args(args: argparse.Namespace) -> ReplayConfig:
    """The ReplayConfig of parsed ``taric replay`` flags."""
    mount = None
    if args.camera_xyz is not None or args.camera_rpy is not None:
        mount = camera_extrinsic(args.camera_xyz or (0.0, 0.0, 0.0), args.camera_rpy or (0.0, 0.0, 0.0))
    return ReplayConfig(
        image_topic=args.image_topic,
        camera_info_topic=args.camera_info_topic,
        odom_topic=args.odom_topic,
        instruction=args.instruction,
        perception_period_s=args.perception_period_s,
        guidance_period_s=args.guidance_period_s,
        base_from_cam=mount,
        tf_static_topic=args.tf_static_topic,
        intrinsics=args.intrinsics,
        stamps=args.stamps,
        odom_tolerance_s=args.odom_tolerance_s,
        seed=args.seed,
    )


def run(args: argparse.Namespace) -> int:
    """``taric replay``: build the backend and configs from the flags, replay, print the summary."""
    from taric.perception.spec import make_perception, vlm_spec_from_args

    try:
        perception = make_perception(vlm_spec_from_args(args))
    except ValueError as error:
        raise SystemExit(f"taric replay: {error}") from None
    try:
        result = replay_bag(
            args.bag,
            perception,
            config_from_args(args),
            out_dir=args.out,
            taric_config=TaricConfig.for_platform(args.platform).ablation(args.ablation),
            rerun=False if args.no_rerun else args.rerun,
        )
    except (ValueError, TypeError, FileNotFoundError, ImportError) as error:
        raise SystemExit(f"taric replay: {error}") from error
    print(result.summary())
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``replay`` to the ``taric`` command's subparsers."""
    parser = subparsers.add_parser("replay", help="run the navigator offline on a ROS 1 / ROS 2 bag")
    _add_arguments(parser)
    parser.set_defaults(run=run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m taric.replay BAG ...`` (the same flags as ``taric replay``)."""
    parser = argparse.ArgumentParser(prog="taric replay", description=__doc__.split("\n\n")[0])
    _add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
