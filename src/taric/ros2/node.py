"""The TARIC ROS 2 node: ``ros2 launch`` the file in ``launch/`` or ``python -m taric.ros2.node``.

It needs ``rclpy`` (and ``tf2_ros``) from a ROS 2 install: ``source /opt/ros/<distro>/setup.bash``
first, in a shell whose Python is the one TARIC is installed in. The module imports without them;
``main()`` and ``TaricNode`` raise an ImportError that says so.

Two layers:

* ``NodeCore`` holds everything that does not need rclpy, so it is tested here with rosbags'
  message types: it turns incoming messages into ``TaricRuntime`` input, builds the runtime on
  the first image it can use, and turns guidance into outgoing messages.
* ``TaricNode`` is the thin rclpy shell: parameters, subscriptions, publishers, tf, timers.

Topics (names are parameters, ``taric.ros2.params``):

=====================  ================================  =============================================
in: image_topic        sensor_msgs/Image or Compressed   ``image_transport`` raw / compressed
in: camera_info_topic  sensor_msgs/CameraInfo            the first one fixes the intrinsics
in: odom_topic         nav_msgs/Odometry                 header.frame_id is the world of every output
in: instruction_topic  std_msgs/String                   a new instruction restarts the episode
out: goal_topic        geometry_msgs/PoseStamped         look-ahead goal (``convert.lookahead_goal``)
out: visible_topic     std_msgs/Bool                     the goal passed the visibility gate
out: memory_topic      sensor_msgs/PointCloud2           particles x, y, z, weight (odometry frame)
out: diagnostics_topic diagnostic_msgs/DiagnosticArray   navigator, runtime and VLM counters, 1 Hz
=====================  ================================  =============================================

Decisions:

* **Rates.** Perception runs as fast as the model allows on the runtime's worker (newest frame
  only), guidance at ``guidance_rate_hz``; goal, visibility and memory are published at every
  guidance tick (from the runtime's guidance thread: rclpy publishers may be used from any
  thread), diagnostics once a second, and STALE until the first guidance.
* **Times.** Frames and odometry are matched by their header stamps (the capture time); the goal
  is stamped with the newest odometry stamp, the pose it was computed at.
* **Camera mounting.** With ``camera_from_tf`` the transform from the image's ``header.frame_id``
  to the odometry's ``child_frame_id`` is looked up in tf (static or not, latest) once, when the
  runtime is built; an image frame with a vertical z axis is taken as the camera body frame and
  gets the optical rotation (``convert.ensure_optical``). Until the lookup succeeds frames are
  dropped with a throttled warning. Without ``camera_from_tf``: ``camera_xyz`` / ``camera_rpy``.
* **Odometry** arriving out of order (an older stamp than the newest) is dropped and counted;
  a jump back in time by more than 1 s (a bag restarted, sim time reset) clears the buffer.
* **Images** are decoded only after odometry and camera_info exist; an image whose size differs
  from the first one is dropped and counted (the navigator's camera is fixed).
* **Instruction.** Parameter ``instruction`` (may change at run time) or a String on
  ``instruction_topic``; the newest wins. Nothing is perceived before the first instruction.
"""

from __future__ import annotations

import array
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from taric.config import TaricConfig
from taric.navigator import TaricNavigator
from taric.perception.base import Perception
from taric.ros2 import convert
from taric.ros2.params import NODE_PARAM_SPECS, NodeSettings, parameter_specs, settings_from_parameters
from taric.runtime import OdometryBuffer, TaricRuntime
from taric.types import Guidance

__all__ = ["ROS_HINT", "NodeCore", "NodeOutputs", "TaricNode", "main", "require_rclpy"]

ROS_HINT = (
    "the TARIC ROS 2 node needs rclpy and tf2_ros from a ROS 2 install: run "
    "`source /opt/ros/<distro>/setup.bash` (Jazzy or later: TARIC needs Python >= 3.11) in this "
    "shell, with the Python that TARIC is installed in (a venv made with --system-site-packages "
    "sees ROS's packages)"
)
_ODOM_RESET_S = 1.0


def require_rclpy() -> Any:
    """The ``rclpy`` module; ImportError with ``ROS_HINT`` when ROS 2 is not sourced."""
    try:
        import rclpy
        import tf2_ros  # noqa: F401  (imported here so that a missing tf2_ros fails early too)
    except ImportError as error:
        raise ImportError(f"{ROS_HINT} ({error})") from error
    return rclpy


@dataclass(frozen=True, kw_only=True, eq=False)
class NodeOutputs:
    """The messages of one guidance tick."""

    goal: Any
    """geometry_msgs/PoseStamped."""
    goal_kind: str
    """"drive", "turn" or "hold" (``convert.LookaheadGoal``)."""
    visible: Any
    """std_msgs/Bool."""
    memory: Any
    """sensor_msgs/PointCloud2."""


class NodeCore:
    """The node without rclpy: messages in, runtime in the middle, messages out (module docstring).

    ``lookup_base_from_frame(base_frame, image_frame)`` returns the 4x4 ``base_from_frame`` or
    None when tf does not know it yet; ``log(level, text)`` reports ("info", "warn", "error").
    """

    def __init__(
        self,
        config: TaricConfig,
        settings: NodeSettings,
        perception: Perception,
        types: convert.MessageTypes,
        *,
        lookup_base_from_frame: Callable[[str, str], NDArray[np.float64] | None] | None = None,
        log: Callable[[str, str], None] | None = None,
        on_outputs: Callable[[NodeOutputs], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not isinstance(config, TaricConfig):
            raise TypeError(f"config must be a TaricConfig, actual type: {type(config).__name__}")
        if not isinstance(settings, NodeSettings):
            raise TypeError(f"settings must be NodeSettings, actual type: {type(settings).__name__}")
        if not isinstance(perception, Perception):
            raise TypeError(f"perception must be a Perception, actual type: {type(perception).__name__}")
        if settings.camera_from_tf and lookup_base_from_frame is None:
            raise ValueError("camera_from_tf needs lookup_base_from_frame (a tf lookup)")
        self.config, self.settings, self.perception, self.types = config, settings, perception, types
        self._lookup = lookup_base_from_frame
        self._log = log or (lambda level, text: None)
        self._on_outputs = on_outputs
        self._clock = clock
        self._lock = threading.Lock()
        self.odometry = OdometryBuffer(max_age_s=60.0)
        self.runtime: TaricRuntime | None = None
        self.camera_info: convert.PinholeCamera | None = None
        self.world_frame: str | None = None
        self.base_frame: str | None = None
        self.base_from_cam: NDArray[np.float64] | None = None
        self.instruction: str = settings.instruction.strip()
        self.lookahead_m = settings.lookahead_m
        self.latest_outputs: NodeOutputs | None = None
        self.counts = dict.fromkeys(
            ("images", "images_waiting", "images_bad_size", "odometry", "odometry_out_of_order", "outputs"), 0
        )
        self._warned_at: dict[str, float] = {}

    # -- inputs (any thread) ------------------------------------------------------------------

    def on_camera_info(self, msg: Any) -> None:
        """The first CameraInfo fixes the intrinsics (``camera_intrinsics``: k or p)."""
        if self.camera_info is None:
            self.camera_info = convert.camera_info_to_camera(msg, intrinsics=self.settings.camera_intrinsics)
            self._log("info", f"camera intrinsics from camera_info: {self.camera_info}")

    def on_odometry(self, msg: Any) -> None:
        sample = convert.odometry_to_pose(msg)
        self.counts["odometry"] += 1
        self.world_frame, self.base_frame = sample.frame_id, sample.child_frame_id
        latest = self.odometry.latest()
        if latest is not None and sample.stamp_s < latest[0]:
            if latest[0] - sample.stamp_s > _ODOM_RESET_S:
                self._warn(
                    "odom_reset", f"odometry went back in time by {latest[0] - sample.stamp_s:.2f} s: reset"
                )
                self.odometry.clear()
            else:
                self.counts["odometry_out_of_order"] += 1
                return
        self.odometry.add(sample.stamp_s, sample.world_from_base)

    def on_image(self, msg: Any) -> bool:
        """A sensor_msgs/Image; True when it went to the runtime."""
        return self._on_frame(msg, convert.image_to_rgb)

    def on_compressed_image(self, msg: Any) -> bool:
        """A sensor_msgs/CompressedImage; True when it went to the runtime."""
        return self._on_frame(msg, convert.compressed_image_to_rgb)

    def on_instruction(self, text: str) -> None:
        """A new instruction (parameter or topic): restarts the episode."""
        if not isinstance(text, str) or not text.strip():
            self._log("warn", f"ignoring an empty instruction {text!r}")
            return
        with self._lock:
            self.instruction = text.strip()
            runtime = self.runtime
        if runtime is not None:
            runtime.set_instruction(self.instruction)
        self._log("info", f"instruction: {self.instruction!r}")

    def set_lookahead(self, lookahead_m: float) -> None:
        if not (math.isfinite(lookahead_m) and lookahead_m > 0):
            raise ValueError(f"lookahead_m must be finite and > 0, actual value: {lookahead_m!r}")
        self.lookahead_m = float(lookahead_m)

    def _on_frame(self, msg: Any, decode: Callable[[Any], NDArray[np.uint8]]) -> bool:
        self.counts["images"] += 1
        if self.camera_info is None or self.odometry.latest() is None:
            self.counts["images_waiting"] += 1
            self._warn("wait_inputs", "waiting for camera_info and odometry before using images")
            return False
        runtime = self.runtime or self._start(convert.normalize_frame(msg.header.frame_id), msg)
        if runtime is None:
            self.counts["images_waiting"] += 1
            return False
        rgb = decode(msg)
        camera = convert.camera_for_image(self.camera_info, rgb.shape[1], rgb.shape[0])
        if camera != runtime.navigator.camera:
            self.counts["images_bad_size"] += 1
            self._warn("size", f"image size {rgb.shape[1]}x{rgb.shape[0]} differs from the first: dropped")
            return False
        return runtime.feed_image(rgb, convert.stamp_to_s(msg.header.stamp), camera)

    def _start(self, image_frame: str, msg: Any) -> TaricRuntime | None:
        """Build and start the runtime once the camera mounting is known."""
        with self._lock:
            if self.runtime is not None:
                return self.runtime
            mount = self._mounting(image_frame)
            if mount is None:
                return None
            if hasattr(msg, "width"):  # a raw image carries its size
                width, height = int(msg.width), int(msg.height)
            else:  # a compressed one is decoded once for it
                height, width = convert.compressed_image_to_rgb(msg).shape[:2]
            assert self.camera_info is not None  # on_image starts it only once camera_info came
            camera = convert.camera_for_image(self.camera_info, width, height)
            self.base_from_cam = mount
            navigator = TaricNavigator(
                self.config, self.perception, camera, np.random.default_rng(self.settings.seed)
            )
            self.runtime = TaricRuntime(
                navigator,
                guidance_rate_hz=self.settings.guidance_rate_hz,
                odometry=self.odometry,
                base_from_cam=mount,
                pose_tolerance_s=max(self.settings.odom_tolerance_s, 1e-6),
                on_guidance=self._guidance,
                clock=self._clock,
            ).start()
            if self.instruction:
                self.runtime.set_instruction(self.instruction)
            else:
                self._log("warn", "no instruction yet: set the 'instruction' parameter or publish one")
            self._log("info", f"runtime started: camera {camera}, base_from_cam\n{mount.round(4)}")
            return self.runtime

    def _mounting(self, image_frame: str) -> NDArray[np.float64] | None:
        if not self.settings.camera_from_tf:
            return convert.camera_extrinsic(self.settings.camera_xyz, self.settings.camera_rpy)
        base_frame = self.base_frame or ""
        base_from_frame = self._lookup(base_frame, image_frame) if self._lookup else None
        if base_from_frame is None:
            self._warn("tf", f"waiting for tf {base_frame!r} <- {image_frame!r} (the camera mounting)")
            return None
        return convert.ensure_optical(base_from_frame, image_frame)[0]

    # -- outputs --------------------------------------------------------------------------------

    def outputs(self, guidance: Guidance) -> NodeOutputs | None:
        """The goal, visibility and memory messages of ``guidance`` at the newest odometry pose;
        None before odometry."""
        latest = self.odometry.latest()
        if latest is None or self.world_frame is None:
            return None
        stamp_s, world_from_base = latest
        goal = convert.lookahead_goal(guidance, world_from_base, self.lookahead_m)
        particles = weights = None
        if self.runtime is not None:
            with self.runtime.navigator_locked() as navigator:
                memory = navigator.memory
                particles = getattr(memory, "particles", None)
                weights = getattr(memory, "weights", None)
                particles = None if particles is None else np.array(particles)
                weights = None if weights is None or particles is None else np.array(weights)
        stamp_s = max(stamp_s, 0.0)
        return NodeOutputs(
            goal=convert.pose_stamped_msg(self.types, goal.world_from_goal, stamp_s, self.world_frame),
            goal_kind=goal.kind,
            visible=convert.bool_msg(self.types, guidance.visible),
            memory=convert.pointcloud2_msg(self.types, particles, weights, stamp_s, self.world_frame),
        )

    def diagnostics(self, stamp_s: float) -> Any:
        """The DiagnosticArray: navigator (STALE before the first guidance), node, runtime, VLM."""
        runtime = self.runtime
        guidance = None if runtime is None else runtime.latest_guidance()
        extra: dict[str, Any] = {"node": dict(self.counts)}
        if runtime is None:
            stats: Any = {"state": "waiting for camera_info, odometry and the camera mounting"}
        else:
            with runtime.navigator_locked() as navigator:
                stats = navigator.stats
                stats = {
                    "steps": stats.steps,
                    "visible_steps": stats.visible_steps,
                    "failures": dict(stats.failures),
                    "modes": dict(stats.modes),
                    "perception_failures": stats.perception_failures,
                }
            extra["runtime"] = runtime.stats
        backend_stats = getattr(self.perception, "stats", None)
        if backend_stats is not None:
            extra["vlm"] = backend_stats
        return convert.diagnostics_msg(self.types, max(stamp_s, 0.0), stats, guidance, extra)

    def _guidance(self, guidance: Guidance) -> None:
        outputs = self.outputs(guidance)
        if outputs is None:
            return
        self.latest_outputs = outputs
        self.counts["outputs"] += 1
        if self._on_outputs is not None:
            self._on_outputs(outputs)

    def stop(self, timeout_s: float = 2.0) -> bool:
        """Stop the runtime (True when its threads ended; see ``TaricRuntime.stop``)."""
        return True if self.runtime is None else self.runtime.stop(timeout_s)

    def _warn(self, key: str, text: str, every_s: float = 5.0) -> None:
        now = self._clock()
        if now - self._warned_at.get(key, -math.inf) >= every_s:
            self._warned_at[key] = now
            self._log("warn", text)


# -- the rclpy shell -------------------------------------------------------------------------------


def _ros_types() -> convert.MessageTypes:
    import importlib

    def lookup(name: str) -> Any:
        package, _, cls = name.split("/")
        return getattr(importlib.import_module(f"{package}.msg"), cls)

    return convert.MessageTypes.from_lookup(lookup, byte_array=lambda data: array.array("B", data))


class TaricNode:
    """The rclpy node around a ``NodeCore`` (``self.node`` is the ``rclpy.node.Node``)."""

    def __init__(self, node_name: str = "taric", perception: Perception | None = None) -> None:
        rclpy = require_rclpy()
        import tf2_ros
        from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
        from rclpy.qos import QoSProfile, qos_profile_sensor_data
        from std_msgs.msg import String

        self._set_result = SetParametersResult
        self.node = rclpy.create_node(node_name)
        logger = self.node.get_logger()
        log = {"info": logger.info, "warn": logger.warning, "error": logger.error}

        def declare(spec: Any) -> Any:
            descriptor = ParameterDescriptor(description=spec.description, read_only=not spec.dynamic)
            return self.node.declare_parameter(spec.name, spec.default, descriptor).value

        # platform and ablation first: they set the defaults of the config parameters
        node_specs = {spec.name: spec for spec in NODE_PARAM_SPECS}
        values = {name: declare(node_specs[name]) for name in ("platform", "ablation")}
        self._specs = {s.name: s for s in parameter_specs(values["platform"], values["ablation"])}
        for name, spec in self._specs.items():
            if name not in values:
                values[name] = declare(spec)
        config, settings = settings_from_parameters(values)
        if perception is None:
            from taric.perception.spec import make_perception

            perception = make_perception(settings.vlm_spec())
        self.settings = settings

        self._tf_buffer = tf2_ros.Buffer()
        self._tf_listener = tf2_ros.TransformListener(self._tf_buffer, self.node)
        reliable = QoSProfile(depth=10)
        types = _ros_types()
        self._pub_goal = self.node.create_publisher(types.PoseStamped, settings.goal_topic, reliable)
        self._pub_visible = self.node.create_publisher(types.Bool, settings.visible_topic, reliable)
        self._pub_memory = self.node.create_publisher(types.PointCloud2, settings.memory_topic, reliable)
        self._pub_diag = self.node.create_publisher(
            types.DiagnosticArray, settings.diagnostics_topic, reliable
        )
        self.core = NodeCore(
            config,
            settings,
            perception,
            types,
            lookup_base_from_frame=self._lookup_tf,
            log=lambda level, text: log[level](text),
            on_outputs=self._publish,
        )

        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import CameraInfo, CompressedImage, Image

        if settings.image_transport == "compressed":
            image_type, on_image = CompressedImage, self.core.on_compressed_image
        else:
            image_type, on_image = Image, self.core.on_image
        self._subs = [
            self.node.create_subscription(
                image_type, settings.image_topic, self._guarded(on_image), qos_profile_sensor_data
            ),
            self.node.create_subscription(
                CameraInfo, settings.camera_info_topic, self._guarded(self.core.on_camera_info),
                qos_profile_sensor_data,
            ),
            self.node.create_subscription(
                Odometry, settings.odom_topic, self._guarded(self.core.on_odometry),
                QoSProfile(depth=50, reliability=qos_profile_sensor_data.reliability),
            ),
            self.node.create_subscription(
                String, settings.instruction_topic, lambda msg: self.core.on_instruction(msg.data), reliable
            ),
        ]  # fmt: skip
        self.node.add_on_set_parameters_callback(self._on_set_parameters)
        self._diag_timer = self.node.create_timer(1.0, self._publish_diagnostics)

    def _guarded(self, callback: Callable[[Any], Any]) -> Callable[[Any], None]:
        """A subscription callback that logs (throttled) instead of raising into the executor."""

        def run(msg: Any) -> None:
            try:
                callback(msg)
            except (ValueError, TypeError) as error:
                self.core._warn(f"cb:{type(error).__name__}:{error}", f"dropped a message: {error}")

        return run

    def _lookup_tf(self, base_frame: str, image_frame: str) -> NDArray[np.float64] | None:
        from rclpy.time import Time

        try:
            stamped = self._tf_buffer.lookup_transform(base_frame, image_frame, Time())
        except Exception:  # tf2 raises several lookup/connectivity/extrapolation exceptions
            return None
        return convert.transform_to_matrix(stamped.transform)

    def _on_set_parameters(self, parameters: list[Any]) -> Any:
        for parameter in parameters:
            spec = self._specs.get(parameter.name)
            if spec is None or not spec.dynamic:
                continue
            try:
                value = spec.check(parameter.value)
                if parameter.name == "instruction":
                    self.core.on_instruction(value)
                elif parameter.name == "lookahead_m":
                    self.core.set_lookahead(value)
            except (TypeError, ValueError) as error:
                return self._set_result(successful=False, reason=str(error))
        return self._set_result(successful=True)

    def _publish(self, outputs: NodeOutputs) -> None:
        self._pub_goal.publish(outputs.goal)
        self._pub_visible.publish(outputs.visible)
        self._pub_memory.publish(outputs.memory)

    def _publish_diagnostics(self) -> None:
        now = self.node.get_clock().now().nanoseconds * 1e-9
        self._pub_diag.publish(self.core.diagnostics(now))

    def destroy(self) -> None:
        """Stop the runtime and destroy the rclpy node."""
        if not self.core.stop():
            self.node.get_logger().warning("the perception worker is still inside a model call")
        self.node.destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point: ``python -m taric.ros2.node --ros-args --params-file taric.yaml``."""
    rclpy = require_rclpy()
    from rclpy.executors import MultiThreadedExecutor

    rclpy.init(args=args)
    node = TaricNode()
    executor = MultiThreadedExecutor()
    executor.add_node(node.node)
    try:
        executor.spin()
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
