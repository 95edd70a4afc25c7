"""``taric/OutdoorVLN-v0``: the simulator as a Gymnasium environment.

    env = gymnasium.make("taric/OutdoorVLN-v0", scene="wild", platform="scout_mini", episode=0)

One ``step`` is one guidance period (1 s) of the robot's 10 Hz controller. Observations are the
camera image and the odometry pose (x, y, yaw in the odometry frame, which starts at the world
frame); ``info`` carries the instruction and, at every step, the ground truth: ``gt_pose``,
``goal_visible`` (in view and range, not fully occluded) and ``distance_to_goal_m``.

Actions: ``{"heading": [yaw rad], "speed": [m/s], "mode": 0 drive | 1 turn in place | 2 stop}``.
The episode terminates on stop (success if the goal is within 3 m and visible without full
occlusion, else "false-stop"), and by the benchmark's own stop rule (``taric.sim.episode.StopRule``,
the one ``run_episode`` applies): takeover and "stuck" (checked every step, i.e. every guidance
period), and, under ``EpisodeConfig.stop_rule="oracle"`` only, success reached by driving
(checked every control tick); under the default "self" rule reaching the goal does not end the
episode, and ``info["oracle_reached"]`` says whether it has been reached. It is truncated at the
time budget. The same actions give the same end, at the same tick, as ``run_episode`` with the
same guidance. Reward: the decrease of the straight-line distance to the goal per step, +10 on
success, -10 on takeover, "stuck" or a false stop (a simple shaping for users who train; the
benchmark does not use it).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from taric.sim.episode import Episode, EpisodeConfig, StopRule, camera_from_base_pose, check_episode
from taric.sim.episodes import sample_episode
from taric.sim.render import Renderer
from taric.sim.robot import Command, Robot
from taric.sim.scenes import SCENES, load_scene
from taric.sim.visibility import goal_visible
from taric.sim.world import PLATFORMS, World

__all__ = ["OutdoorVLNEnv"]

DRIVE, TURN_IN_PLACE, STOP = 0, 1, 2


class OutdoorVLNEnv(gym.Env):
    """Long-range outdoor VLN in a Wild or Suburban world (see the module docstring)."""

    # gymnasium's Env annotates metadata as an instance attribute, though it is a class one
    metadata: ClassVar[dict[str, Any]] = {  # type: ignore[misc]
        "render_modes": ["rgb_array"],
        "render_fps": 1,
    }

    def __init__(
        self,
        scene: str = "wild",
        platform: str = "scout_mini",
        episode: int | Episode = 0,
        *,
        scene_seed: int = 0,
        episode_seed: int = 0,
        config: EpisodeConfig | None = None,
        world: World | None = None,
        render_mode: str | None = None,
        cache_dir: str | None = None,
    ) -> None:
        if scene not in SCENES:
            raise ValueError(f"scene must be one of {SCENES}, actual value: {scene!r}")
        if platform not in PLATFORMS:
            raise ValueError(f"platform must be one of {sorted(PLATFORMS)}, actual value: {platform!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', actual value: {render_mode!r}")
        self.config = config or EpisodeConfig()
        self.world = world if world is not None else load_scene(scene, scene_seed, cache_dir=cache_dir)
        if isinstance(episode, Episode):
            self.episode = episode
        elif isinstance(episode, (int, np.integer)) and episode >= 0:
            self.episode = sample_episode(
                self.world, platform, int(episode), episode_seed, config=self.config
            )
        else:
            raise ValueError(f"episode must be an Episode or an index >= 0, actual value: {episode!r}")
        check_episode(self.world, self.episode)
        self.render_mode = render_mode
        self.camera = self.config.camera()
        self.renderer = Renderer(self.world, self.camera, max_range_m=self.config.max_range_m)
        max_speed = PLATFORMS[self.episode.platform].max_speed_mps
        self.observation_space = spaces.Dict(
            {
                "rgb": spaces.Box(0, 255, (self.camera.height, self.camera.width, 3), dtype=np.uint8),
                "odom": spaces.Box(-np.inf, np.inf, (3,), dtype=np.float64),
            }
        )
        self.action_space = spaces.Dict(
            {
                "heading": spaces.Box(-math.pi, math.pi, (1,), dtype=np.float32),
                "speed": spaces.Box(0.0, max_speed, (1,), dtype=np.float32),
                "mode": spaces.Discrete(3),
            }
        )
        self._robot: Robot | None = None
        self._rgb: np.ndarray | None = None

    # -- gymnasium API ---------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._robot = Robot(
            self.world, self.episode.platform, self.episode.start_xy_yaw, self.np_random, self.config.drift
        )
        self._t_s, self._tick = 0.0, 0
        self._stop = StopRule(self.world, self.episode, self.config)
        self._oracle_reached = False
        self._stop.note((float(self._robot.gt[0]), float(self._robot.gt[1])))
        self._distance = self._distance_now()
        return self._observation(), self._info(termination=None)

    def step(self, action: dict[str, Any]):
        if self._robot is None:
            raise RuntimeError("call reset() before step()")
        command = self._command(action)
        reward, termination = 0.0, None
        oracle = self.config.stop_rule == "oracle"
        if command.stop:
            reached = self._stop.reached(self._distance_now(), self._camera_pose())
            termination = "success" if reached else "false-stop"
        else:
            ticks = max(1, round(self.config.guidance_period_s / self.config.control_period_s))
            for _ in range(ticks):
                outcome = self._robot.step(command, self.config.control_period_s)
                self._tick += 1
                self._t_s = self._tick * self.config.control_period_s
                if outcome.takeover:
                    termination = "takeover"
                    break
                if not self._oracle_reached and self._stop.reached_by(self._robot):
                    self._oracle_reached = True
                    if oracle:
                        termination = "success"
                        break
            if termination is None:
                self._stop.note((float(self._robot.gt[0]), float(self._robot.gt[1])))
                if self._stop.stuck():
                    termination = "stuck"
        distance = self._distance_now()
        reward += self._distance - distance
        self._distance = distance
        if termination == "success":
            reward += 10.0
        elif termination in ("takeover", "false-stop", "stuck"):
            reward -= 10.0
        truncated = termination is None and self._t_s >= self.config.budget_s(self.episode)
        return (
            self._observation(),
            float(reward),
            termination is not None,
            bool(truncated),
            self._info(termination),
        )

    def render(self):
        if self.render_mode == "rgb_array":
            return None if self._rgb is None else self._rgb.copy()
        return None

    # -- helpers -------------------------------------------------------------------------------

    def _command(self, action: dict[str, Any]) -> Command:
        try:
            heading = float(np.asarray(action["heading"]).reshape(-1)[0])
            speed = float(np.asarray(action["speed"]).reshape(-1)[0])
            mode = int(np.asarray(action["mode"]).reshape(-1)[0])
        except (KeyError, TypeError, IndexError, ValueError) as error:
            raise ValueError(
                f"action must be a dict with heading, speed and mode, actual value: {action!r}"
            ) from error
        if not (math.isfinite(heading) and math.isfinite(speed)):
            raise ValueError(f"action heading and speed must be finite, actual value: {action!r}")
        if mode not in (DRIVE, TURN_IN_PLACE, STOP):
            raise ValueError(
                f"action mode must be 0 (drive), 1 (turn in place) or 2 (stop), actual value: {mode}"
            )
        return Command(
            heading_rad=heading,
            speed_mps=max(0.0, speed),
            turn_in_place=mode == TURN_IN_PLACE,
            stop=mode == STOP,
        )

    # the helpers below run after reset(), which made the robot

    def _camera_pose(self) -> np.ndarray:
        assert self._robot is not None
        return camera_from_base_pose(self._robot.world_from_base, self.config.camera_height_m)

    def _observation(self) -> dict[str, np.ndarray]:
        assert self._robot is not None
        rgb = self.renderer.render(self._camera_pose()).rgb
        assert rgb is not None  # a colour render (not rgb=False)
        self._rgb = rgb
        return {"rgb": rgb, "odom": self._robot.odom.astype(np.float64).copy()}

    def _distance_now(self) -> float:
        assert self._robot is not None
        goal_xy = np.asarray(self.world.objects[self.episode.goal_index].position_m[:2])
        return float(np.linalg.norm(self._robot.gt[:2] - goal_xy))

    def _info(self, termination: str | None) -> dict[str, Any]:
        assert self._robot is not None
        return {
            "instruction": self.episode.instruction,
            "gt_pose": self._robot.gt.copy(),
            "goal_visible": goal_visible(
                self.world,
                self.episode.goal_index,
                self._camera_pose(),
                self.camera,
                max_range_m=self.config.max_range_m,
            ),
            "distance_to_goal_m": self._distance_now(),
            "termination": termination,
            "oracle_reached": self._oracle_reached,
            "t_s": self._t_s,
        }
