"""One simulated episode with the paper's three layers in simulated time (paper, Runtime Analysis).

* **Perception** every ``perception_period_s`` (2.8 s, with seeded jitter; one model call runs at a
  time, so when the latency equals the period a capture waits for the model and the jitter only
  lengthens the period): a frame is rendered at
  the capture time with the robot's ground-truth camera pose (for the picture) and its odometry
  poses (for the navigator); the model result is applied ``perception_latency_s`` later, with the
  poses of its capture time, never the current ones, and guidance is then read out at the current
  pose.
* **Guidance** every ``guidance_period_s`` (1 s): ``guide()`` at the current odometry pose gives
  the executable heading. A guidance step is the metrics' step.
* **Control** every ``control_period_s`` (0.1 s): the robot's controller tracks the heading. A
  guidance with a ``clearance_m`` (TARIC's latency-proof grounding, ``taric.nearfield``; every
  method may set one, none of the others does) is driven no farther than that from the odometry
  pose it was read at: the control layer then stops forward motion and keeps turning to the
  heading until the next readout.

Termination, the same for every method (a project decision; the paper leaves the stop rule open).
``EpisodeConfig.stop_rule`` chooses who stops the robot:

* ``"self"`` (the default, the benchmark's headline): the **method** decides. The episode ends when
  a guidance carries ``stop`` (``Guidance.stop``): the robot halts and the episode is a *success*
  when its final distance to the goal is below ``stop_radius_m`` (3 m) with the goal visible
  without full occlusion from where it stopped (the paper's success: "final distance below 3 m",
  the robot having stopped there), else a *false-stop*. Coming within 3 m of the goal does not end
  the episode; the first moment it happens (checked every control tick, as below) is recorded as
  the *oracle reach* (``EpisodeResult.oracle_success``, with the path length and time then), so
  one run gives both the self-stop SR and the oracle-stop SR of the same trajectory.
* ``"oracle"``: the episode ends in *success* the moment the robot is within ``stop_radius_m`` of
  the goal with the goal visible (checked every control tick): an oracle stops it, and a method's
  ``stop`` is a *false-stop* unless it comes at that moment. This was the benchmark's rule until
  self-stop existed; the oracle-stop SR of a ``"self"`` run equals it on every trajectory whose
  method does not stop before the oracle reach.

For either rule, *takeover* when the robot enters terrain its platform cannot enter, *stuck* when every
ground-truth position of the last ``stall_window_s`` lies within ``stall_radius_m`` of the current
one (5 m in 300 s: a robot parked at a distractor or turning in place for 100 perception updates;
a robot that drives out and back is not stuck; ends what would be a timeout early, so that a
benchmark does not spend most of its time simulating robots that wait),
*timeout* when the time budget runs out. Guidance without an executable heading stops the robot (it
never drives blind).
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from taric.geometry import PinholeCamera, forward_camera_pose
from taric.sim.render import Renderer
from taric.sim.robot import Command, DriftConfig, Robot
from taric.sim.visibility import goal_visible
from taric.sim.world import PLATFORMS, World
from taric.types import Guidance, Observation

__all__ = [
    "STOP_RULES",
    "TERMINATIONS",
    "Episode",
    "EpisodeConfig",
    "EpisodeResult",
    "GuidanceSource",
    "StepRecord",
    "StopRule",
    "camera_from_base_pose",
    "check_episode",
    "run_episode",
]


STOP_RULES = ("self", "oracle")
"""``EpisodeConfig.stop_rule`` values (module docstring)."""
TERMINATIONS = ("success", "false-stop", "takeover", "stuck", "timeout")
"""How an episode ends (module docstring), in report order."""


@dataclass(frozen=True, kw_only=True)
class Episode:
    """A (start, goal, instruction) to replay identically for every method."""

    scene: str
    scene_seed: int
    index: int
    platform: str
    start_xy_yaw: tuple[float, float, float]
    goal_index: int
    """Index of the goal object in ``world.objects``."""
    instruction: str
    goal_phrase: str
    exploration_phrase: str
    shortest_path_m: float
    """Shortest traversable path for the platform (the SPL denominator)."""
    cue_available_start: bool = False
    """Whether the goal is visible from the start pose."""

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Episode:
        data = dict(data)
        data["start_xy_yaw"] = tuple(float(v) for v in data["start_xy_yaw"])
        return cls(**data)

    def to_json(self) -> str:
        return json.dumps(self.to_dict())


@dataclass(frozen=True, kw_only=True)
class EpisodeConfig:
    """Rates, latencies, budget and camera of a simulated episode."""

    perception_period_s: float = 2.8
    perception_jitter_s: float = 0.3
    """Uniform jitter (+-) of the period, seeded."""
    perception_latency_s: float = 2.8
    """Time from capture to the result being applied (the paper's ~2.8 s per VLM update)."""
    guidance_period_s: float = 1.0
    control_period_s: float = 0.1
    time_budget_s: float | None = None
    """None: 3 x the shortest path at the cruise speed, plus 120 s."""
    stop_radius_m: float = 3.0
    stall_window_s: float | None = 300.0
    """Stuck rule: the episode ends ("stuck", a failure) when the robot has stayed within
    ``stall_radius_m`` of its current position for this long (every guidance step of the window);
    None disables it."""
    stall_radius_m: float = 5.0
    cruise_speed_mps: float = 0.8
    """Forward speed commanded on a clear heading (before the terrain factor), capped by the
    platform's top speed. Project decision: with results 2.8-5.6 s old when acted on, the robot
    covers 2-5 m on a stale view; the paper does not state its speed."""
    camera_height_m: float = 0.8
    image_width_px: int = 640
    """Camera image width, pixels."""
    image_height_px: int = 480
    """Camera image height, pixels."""
    hfov_deg: float = 90.0
    max_range_m: float = 1200.0
    """Render and ground-truth visibility range: past the 1000 m farthest start, so that a start can
    be cue-available (a goal 2-4 m wide is ~1 px there: visible to the ground truth, hard to detect)."""
    drift: DriftConfig = field(default_factory=DriftConfig)
    stop_rule: str = "self"
    """Who ends an episode at the goal (module docstring): "self", the method's ``Guidance.stop``
    (the paper's success, the default), or "oracle", the first moment within ``stop_radius_m``
    with the goal visible."""

    def __post_init__(self) -> None:
        if self.stop_rule not in STOP_RULES:
            raise ValueError(f"stop_rule must be one of {STOP_RULES}, actual value: {self.stop_rule!r}")
        for name in ("perception_period_s", "guidance_period_s", "control_period_s", "stop_radius_m"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, actual value: {getattr(self, name)}")
        if not 0.0 <= self.perception_jitter_s < self.perception_period_s:
            raise ValueError(
                f"perception_jitter_s must be in [0, period), actual value: {self.perception_jitter_s}"
            )
        if self.stall_window_s is not None and not self.stall_window_s >= self.guidance_period_s:
            raise ValueError(
                f"stall_window_s must be >= guidance_period_s or None, actual value: {self.stall_window_s}"
            )
        if not self.stall_radius_m >= 0.0:
            raise ValueError(f"stall_radius_m must be >= 0, actual value: {self.stall_radius_m}")
        if self.perception_latency_s < 0.0:
            raise ValueError(f"perception_latency_s must be >= 0, actual value: {self.perception_latency_s}")

    def camera(self) -> PinholeCamera:
        return PinholeCamera.from_hfov(self.image_width_px, self.image_height_px, math.radians(self.hfov_deg))

    def budget_s(self, episode: Episode) -> float:
        if self.time_budget_s is not None:
            return self.time_budget_s
        speed = min(self.cruise_speed_mps, PLATFORMS[episode.platform].max_speed_mps)
        return 3.0 * episode.shortest_path_m / speed + 120.0


class GuidanceSource(Protocol):
    """The three-layer interface ``TaricNavigator`` offers (policies implement the same)."""

    def reset(self, instruction: str): ...

    def perceive(self, obs: Observation): ...

    def update(self, result) -> Guidance: ...

    def guide(self, world_from_base: NDArray[np.float64]) -> Guidance: ...


@dataclass(frozen=True)
class StepRecord:
    """One guidance step (the metrics' step)."""

    t_s: float
    xy_m: tuple[float, float]
    """Ground-truth position."""
    odom_xy_m: tuple[float, float]
    visible: bool
    """Ground truth: goal in view, in range, not fully occluded."""
    mode: str
    distance_m: float
    """Ground-truth distance to the goal."""


@dataclass(frozen=True, kw_only=True)
class EpisodeResult:
    episode: Episode
    termination: str
    """One of ``TERMINATIONS``: "success", "false-stop" (the method stopped, not within 3 m of a
    visible goal), "takeover", "stuck" or "timeout"."""
    success: bool
    """The paper's success under the episode's stop rule (module docstring)."""
    final_distance_m: float
    path_length_m: float
    duration_s: float
    steps: list[StepRecord]
    perception_updates: int
    perception_failures: int
    oracle_success: bool = False
    """The robot came within ``stop_radius_m`` of the goal with the goal visible before the
    episode ended: what an oracle stop would have made a success (equal to ``success`` under the
    "oracle" rule)."""
    oracle_path_length_m: float | None = None
    """Path length at the oracle reach (the oracle-stop SPL's p), None without one."""
    oracle_duration_s: float | None = None
    """Time of the oracle reach, None without one."""
    stop_rule: str = "self"
    """The ``EpisodeConfig.stop_rule`` the episode ran under."""

    @property
    def positions(self) -> NDArray[np.float64]:
        return np.array([s.xy_m for s in self.steps])

    @property
    def visible(self) -> NDArray[np.bool_]:
        return np.array([s.visible for s in self.steps])


def camera_from_base_pose(world_from_base: NDArray[np.float64], height_m: float) -> NDArray[np.float64]:
    """``world_from_cam`` of the robot's level, forward-looking camera (``geometry.forward_camera_pose``)."""
    return forward_camera_pose(world_from_base, height_m)


def _command(guidance: Guidance | None, max_speed_mps: float) -> Command:
    if guidance is None:
        return Command(heading_rad=None, speed_mps=0.0)
    if guidance.stop:
        return Command(stop=True)  # the method has arrived
    if guidance.turn_in_place:
        return Command(heading_rad=guidance.turn_target_rad, turn_in_place=True)
    if guidance.heading_rad is None or not math.isfinite(guidance.heading_rad):
        return Command(stop=True)  # no executable heading: do not drive blind
    return Command(heading_rad=guidance.heading_rad, speed_mps=max_speed_mps)


_CLEARANCE_MARGIN_M = 0.1
"""The control layer stops forward motion this much before a guidance's ``clearance_m`` is driven:
a control tick's travel at the cruise speed (0.08 m)."""


def _hold(command: Command) -> Command:
    """``command`` without forward motion: the control layer has driven the guidance's clearance
    (``Guidance.clearance_m``); the robot keeps turning to the heading and waits for a readout."""
    if command.stop or command.turn_in_place or command.heading_rad is None:
        return command
    return Command(heading_rad=command.heading_rad, speed_mps=0.0)


class StopRule:
    """The stop rule of the module docstring, one implementation for ``run_episode`` and the
    Gymnasium env (``taric.sim.env``): *reached* within ``stop_radius_m`` of the goal with the goal
    visible without full occlusion (a success where the method stops, the oracle reach when it
    does not), asked at every control tick (``reached_by``) and at every guidance step and stop
    (``reached``, with the step record's distance); *stuck* over the stall window,
    asked at guidance steps (``stuck``, after ``note``); *takeover* is the robot's own outcome
    (``Robot.step``). Construction checks nothing beyond ``EpisodeConfig``'s own validation."""

    def __init__(self, world: World, episode: Episode, config: EpisodeConfig) -> None:
        self.world = world
        self.goal_index = episode.goal_index
        self.config = config
        self.goal_xy = np.asarray(world.objects[episode.goal_index].position_m[:2])
        self._goal_x, self._goal_y = float(self.goal_xy[0]), float(self.goal_xy[1])
        self._near_m2 = _near_squared(config.stop_radius_m)
        self.stall_steps = (
            None if config.stall_window_s is None else round(config.stall_window_s / config.guidance_period_s)
        )
        """Guidance steps in the stall window (None: no stuck rule)."""
        self._history: list[tuple[float, float]] = []

    def _visible(self, world_from_cam: NDArray[np.float64]) -> bool:
        return goal_visible(
            self.world,
            self.goal_index,
            world_from_cam,
            max_range_m=self.config.max_range_m,
            require_view=False,
        )

    def reached(self, distance_m: float, world_from_cam: NDArray[np.float64]) -> bool:
        """Success at a guidance step: ``distance_m`` (the ground truth's) and the camera pose then."""
        return distance_m < self.config.stop_radius_m and self._visible(world_from_cam)

    def reached_by(self, robot: Robot) -> bool:
        """Success at a control tick, from the robot's ground truth (a cheap pre-test first)."""
        x_m, y_m, _ = robot.gt_xy_yaw
        if (x_m - self._goal_x) ** 2 + (y_m - self._goal_y) ** 2 > self._near_m2:
            return False
        if not float(np.linalg.norm(robot.gt[:2] - self.goal_xy)) < self.config.stop_radius_m:
            return False
        return self._visible(camera_from_base_pose(robot.world_from_base, self.config.camera_height_m))

    def note(self, xy_m: tuple[float, float]) -> None:
        """The ground-truth position at a guidance step (the stuck rule's history)."""
        self._history.append(xy_m)

    def stuck(self) -> bool:
        """Every position noted over the stall window lies within ``stall_radius_m`` of the last."""
        steps, history = self.stall_steps, self._history
        if steps is None or len(history) <= steps:
            return False
        x_m, y_m = history[-1]
        then = history[-1 - steps]
        radius = self.config.stall_radius_m
        # the net displacement is a cheap necessary test; then every step of the window
        if math.hypot(x_m - then[0], y_m - then[1]) >= radius:
            return False
        window = np.array(history[-1 - steps :]) - (x_m, y_m)
        return float(np.max(np.hypot(window[:, 0], window[:, 1]))) < radius


def run_episode(
    world: World,
    episode: Episode,
    navigator: GuidanceSource,
    rng: np.random.Generator,
    config: EpisodeConfig | None = None,
    renderer: Renderer | None = None,
    on_update: Callable[[object, Guidance], None] | None = None,
    *,
    render_rgb: bool = True,
) -> EpisodeResult:
    """Drive one episode; ``rng`` drives the robot's drift and the perception jitter only.

    ``on_update(result, guidance)`` is called after each perception result is integrated (for
    visualisation); it must not change the navigator.

    ``render_rgb=False`` skips the colour image, for a perception that reads only the frame's depth
    and labels (``SimPerception``; ``taric.eval`` asks its ``reads_rgb``): each observation's ``rgb``
    is then a read-only black image and ``extras["frame"]`` a ``RunFrame`` (``Renderer.render_runs``:
    the same depth and labels as runs, its pixel arrays built only if read), and the episode is
    otherwise identical up to float rounding (``SimPerception`` sums its statistics over the runs).
    """
    if not isinstance(render_rgb, bool):
        raise TypeError(f"render_rgb must be a bool, actual type: {type(render_rgb).__name__}")
    config = config or EpisodeConfig()
    camera = config.camera()
    renderer = renderer or Renderer(world, camera, max_range_m=config.max_range_m)
    check_episode(world, episode)
    drift_rng, jitter_rng = rng.spawn(2)  # the capture schedule must not depend on the path driven
    robot = Robot(world, episode.platform, episode.start_xy_yaw, drift_rng, config.drift)
    goal_xy = np.asarray(world.objects[episode.goal_index].position_m[:2])
    stop = StopRule(world, episode, config)
    navigator.reset(episode.instruction)
    budget_s = config.budget_s(episode)
    dt = config.control_period_s
    ticks_per_guidance = max(1, round(config.guidance_period_s / dt))
    next_capture_s, pending, guidance = 0.0, None, None
    steps: list[StepRecord] = []
    updates = failures = 0
    termination, t_s, tick = "timeout", 0.0, 0
    oracle_at: tuple[float, float] | None = None  # (path length, time) of the oracle reach
    self_stop = config.stop_rule == "self"
    command_for = _CommandCache(config.cruise_speed_mps)
    cleared_for: Guidance | None = None  # the guidance whose clearance is being driven
    cleared_from = (0.0, 0.0)  # the odometry position it was read at

    def stopped() -> str:
        """The outcome of the method's stop here (module docstring); records the final step."""
        nonlocal oracle_at
        cam = camera_from_base_pose(robot.world_from_base, config.camera_height_m)
        record = _record(world, episode, robot, camera, config, t_s, guidance, cam)
        steps.append(record)
        if not stop.reached(record.distance_m, cam):
            return "false-stop"
        if oracle_at is None:
            oracle_at = (robot.distance_m, t_s)
        return "success"

    while t_s <= budget_s:
        if pending is not None and t_s >= pending[0] - 1e-9:
            guidance = navigator.update(pending[1])
            if on_update is not None:
                on_update(pending[1], guidance)
            guidance = navigator.guide(robot.odom_from_base)  # read out at the current pose
            updates += 1
            failures += int(bool(getattr(pending[1], "failures", ())))
            pending = None
            if guidance.stop:
                termination = stopped()
                break
        if t_s >= next_capture_s - 1e-9 and pending is None:
            pending = (
                t_s + config.perception_latency_s,
                navigator.perceive(_observe(robot, renderer, camera, config, t_s, render_rgb)),
            )
            jitter = jitter_rng.uniform(-config.perception_jitter_s, config.perception_jitter_s)
            next_capture_s = t_s + config.perception_period_s + jitter
        if tick % ticks_per_guidance == 0:
            if guidance is not None:
                guidance = navigator.guide(robot.odom_from_base)
                if guidance.stop:
                    termination = stopped()
                    break
            cam = camera_from_base_pose(robot.world_from_base, config.camera_height_m)
            record = _record(world, episode, robot, camera, config, t_s, guidance, cam)
            steps.append(record)
            if oracle_at is None and stop.reached(record.distance_m, cam):
                oracle_at = (robot.distance_m, t_s)
                if not self_stop:
                    termination = "success"
                    break
            stop.note(record.xy_m)
            if stop.stuck():
                termination = "stuck"
                break
        command = command_for(guidance)
        if guidance is not None and guidance.clearance_m is not None:
            if guidance is not cleared_for:  # a new readout: its clearance counts from here
                cleared_for, cleared_from = guidance, robot.odom_xy_yaw[:2]
            x_m, y_m, _ = robot.odom_xy_yaw
            if (
                math.hypot(x_m - cleared_from[0], y_m - cleared_from[1])
                >= guidance.clearance_m - _CLEARANCE_MARGIN_M
            ):
                command = _hold(command)
        outcome = robot.step(command, dt)
        tick += 1
        t_s = tick * dt
        if outcome.takeover:
            termination = "takeover"
            break
        if oracle_at is None and stop.reached_by(robot):
            oracle_at = (robot.distance_m, t_s)
            if not self_stop:
                steps.append(_record(world, episode, robot, camera, config, t_s, guidance))
                termination = "success"
                break
    final_distance = float(np.linalg.norm(robot.gt[:2] - goal_xy))
    if termination in ("takeover", "timeout"):  # the terminal state is a step too; a stop or a
        # success records its own, a stuck episode ends on the guidance step that found it stuck
        steps.append(_record(world, episode, robot, camera, config, t_s, guidance))
    return EpisodeResult(
        episode=episode,
        termination=termination,
        success=termination == "success",
        final_distance_m=final_distance,
        path_length_m=robot.distance_m,
        duration_s=t_s,
        steps=steps,
        perception_updates=updates,
        perception_failures=failures,
        oracle_success=oracle_at is not None,
        oracle_path_length_m=None if oracle_at is None else oracle_at[0],
        oracle_duration_s=None if oracle_at is None else oracle_at[1],
        stop_rule=config.stop_rule,
    )


def check_episode(world: World, episode: Episode) -> None:
    """The episode must belong to this world (same scene and seed) and name one of its objects."""
    if (episode.scene, episode.scene_seed) != (world.name, world.seed):
        raise ValueError(
            f"episode is for scene {episode.scene!r} seed {episode.scene_seed}, "
            f"the world is {world.name!r} seed {world.seed}"
        )
    if not 0 <= episode.goal_index < len(world.objects):
        raise ValueError(f"goal index out of range: {episode.goal_index}")
    if episode.platform not in PLATFORMS:
        raise ValueError(f"platform must be one of {sorted(PLATFORMS)}, actual value: {episode.platform!r}")


class _CommandCache:
    """``_command`` of the latest guidance, rebuilt only when the fields it reads change (guidance
    changes at most once a guidance step; the command is asked for every control tick)."""

    def __init__(self, max_speed_mps: float) -> None:
        self.max_speed_mps = max_speed_mps
        self._key: tuple | None = None
        self._command = _command(None, max_speed_mps)

    def __call__(self, guidance: Guidance | None) -> Command:
        key = (
            None
            if guidance is None
            else (guidance.stop, guidance.turn_in_place, guidance.turn_target_rad, guidance.heading_rad)
        )
        if key != self._key:
            self._key, self._command = key, _command(guidance, self.max_speed_mps)
        return self._command


def _near_squared(radius_m: float) -> float:
    """A squared distance past which the robot is surely farther than ``radius_m`` from the goal,
    whatever the rounding of the exact distance (the margin is far above it)."""
    return (radius_m * (1.0 + 1e-9) + 1e-9) ** 2


def _record(
    world: World,
    episode: Episode,
    robot: Robot,
    camera: PinholeCamera,
    config: EpisodeConfig,
    t_s: float,
    guidance: Guidance | None,
    cam: NDArray[np.float64] | None = None,
) -> StepRecord:
    """The step record; ``cam`` is the ground-truth ``world_from_cam`` when the caller has it."""
    goal_xy = np.asarray(world.objects[episode.goal_index].position_m[:2])
    if cam is None:
        cam = camera_from_base_pose(robot.world_from_base, config.camera_height_m)
    x_m, y_m, _ = robot.gt_xy_yaw
    odom_x_m, odom_y_m, _ = robot.odom_xy_yaw
    return StepRecord(
        t_s=t_s,
        xy_m=(x_m, y_m),
        odom_xy_m=(odom_x_m, odom_y_m),
        visible=goal_visible(world, episode.goal_index, cam, camera, max_range_m=config.max_range_m),
        mode=guidance.mode if guidance is not None else "none",
        distance_m=float(np.linalg.norm(robot.gt[:2] - goal_xy)),
    )


@functools.lru_cache(maxsize=8)
def _black(height: int, width: int) -> NDArray[np.uint8]:
    """A read-only black (height, width, 3) image that costs no memory (a broadcast view), one per
    size (``np.broadcast_to`` costs ~10 us, at every capture)."""
    return np.broadcast_to(np.zeros((1, 1, 3), dtype=np.uint8), (height, width, 3))


def _observe(
    robot: Robot,
    renderer: Renderer,
    camera: PinholeCamera,
    config: EpisodeConfig,
    t_s: float,
    render_rgb: bool = True,
) -> Observation:
    """The frame at the true camera pose, with the odometry poses the robot's software knows."""
    true_cam = camera_from_base_pose(robot.world_from_base, config.camera_height_m)
    frame = renderer.render(true_cam) if render_rgb else renderer.render_runs(true_cam)
    odom_base = robot.odom_from_base
    return Observation(
        rgb=frame.rgb if frame.rgb is not None else _black(camera.height, camera.width),
        stamp_s=t_s,
        camera=camera,
        world_from_cam=camera_from_base_pose(odom_base, config.camera_height_m),
        world_from_base=odom_base,
        extras={"frame": frame, "world_from_cam_gt": true_cam},
    )
