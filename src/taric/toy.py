"""A scripted planar toy world for the navigator: fast, deterministic, no rendering.

The world is a flat plane with a goal (a 3 m tall "red library entrance" 150 m away), a pond
the robot cannot enter that lies across the straight line to the goal, a wall that hides the
goal for part of the route (a cue-free phase), and a lawn the exploration phrase names.
``GeometricPerception`` implements the real ``Perception`` interface from this geometry with
seeded noise: a tile's goal score is high where the goal projects and fades with distance; an
exploration tile scores by how well its direction points at the lawn; a sector scores 0.9 when
its near field (1-6 m, five rays across the sector) keeps the robot's half-width off the pond
and 0.1 otherwise. The robot is a unicycle
that turns at a bounded rate towards the guidance heading. It exercises the whole pipeline:
exploration, goal cue, grounding around the pond, and the memory through the occlusion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from taric.config import TaricConfig
from taric.geometry import (
    PinholeCamera,
    forward_camera_pose,
    invert_pose,
    pose_from_xy_yaw,
    transform_points,
    wrap_angle,
    yaw_of,
)
from taric.navigator import TaricNavigator
from taric.perception.base import Perception
from taric.perception.vlm import split_instruction
from taric.traversability import sector_edges_rad
from taric.types import Guidance, Observation, Phrases

__all__ = ["DemoResult", "DemoWorld", "GeometricPerception", "run_demo"]

ROBOT_RADIUS_M = 0.4
"""Half the robot's width: a sector is blocked when its near field passes closer to the pond."""

INSTRUCTION = (
    "Deliver the package to the red library entrance. Follow the path along the lawn, "
    "go around the pond, then reach the library."
)


@dataclass(frozen=True, kw_only=True)
class DemoWorld:
    """Planar toy world (metres, world frame)."""

    goal_in_world: tuple[float, float, float] = (150.0, 30.0, 1.5)
    pond_center: tuple[float, float] = (60.0, 12.0)
    pond_radius_m: float = 14.0
    wall: tuple[tuple[float, float], tuple[float, float]] = ((80.0, 19.0), (80.0, 45.0))
    lawn_in_world: tuple[float, float] = (140.0, 40.0)
    visibility_range_m: float = 250.0
    camera_height_m: float = 1.0

    def in_pond(self, xy: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether points (..., 2) lie in the pond."""
        return np.linalg.norm(np.asarray(xy) - np.asarray(self.pond_center), axis=-1) < self.pond_radius_m

    def occluded(self, from_xy: NDArray[np.float64]) -> bool:
        """Whether the wall cuts the line of sight from ``from_xy`` to the goal."""
        (ax, ay), (bx, by) = self.wall
        p, q = np.asarray(from_xy, dtype=float), np.asarray(self.goal_in_world[:2])
        return _segments_cross(p, q, np.array([ax, ay]), np.array([bx, by]))


def _segments_cross(p1: NDArray, p2: NDArray, q1: NDArray, q2: NDArray) -> bool:
    def orient(a: NDArray, b: NDArray, c: NDArray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    return orient(p1, p2, q1) * orient(p1, p2, q2) < 0 and orient(q1, q2, p1) * orient(q1, q2, p2) < 0


@dataclass
class GeometricPerception(Perception):
    """Perception computed from the toy world's geometry with seeded noise (see module docstring)."""

    world: DemoWorld
    rng: np.random.Generator
    noise: float = 0.03
    calls: int = field(default=0, init=False)
    goal_phrase: str | None = field(default=None, init=False)

    def parse_instruction(self, instruction: str) -> Phrases:
        phrases = split_instruction(instruction)
        self.goal_phrase = phrases.goal
        return phrases

    def _noisy(self, scores: NDArray[np.float64]) -> NDArray[np.float64]:
        self.calls += 1
        return np.clip(scores + self.rng.normal(0.0, self.noise, scores.shape), 0.0, 1.0)

    def score_tiles(
        self, obs: Observation, boxes_px: NDArray[np.float64], phrase: str
    ) -> NDArray[np.float64]:
        boxes = np.asarray(boxes_px, dtype=float)
        if phrase == self.goal_phrase:
            return self._noisy(self._goal_scores(obs, boxes))
        return self._noisy(self._lawn_scores(obs, boxes))

    def _goal_scores(self, obs: Observation, boxes: NDArray[np.float64]) -> NDArray[np.float64]:
        scores = np.full(len(boxes), 0.05)
        cam_xy = obs.world_from_cam[:2, 3]
        goal = np.asarray(self.world.goal_in_world)
        distance = float(np.linalg.norm(goal[:2] - cam_xy))
        if distance > self.world.visibility_range_m or self.world.occluded(cam_xy):
            return scores
        pixel, in_front = obs.camera.project(transform_points(invert_pose(obs.world_from_cam), goal))
        if not in_front or not (0 <= pixel[0] < obs.camera.width and 0 <= pixel[1] < obs.camera.height):
            return scores
        inside = (
            (boxes[:, 0] <= pixel[0])
            & (pixel[0] < boxes[:, 2])
            & (boxes[:, 1] <= pixel[1])
            & (pixel[1] < boxes[:, 3])
        )
        scores[inside] = float(np.clip(40.0 / distance, 0.15, 0.95))
        return scores

    def _lawn_scores(self, obs: Observation, boxes: NDArray[np.float64]) -> NDArray[np.float64]:
        cam_xy = obs.world_from_cam[:2, 3]
        to_lawn = math.atan2(self.world.lawn_in_world[1] - cam_xy[1], self.world.lawn_in_world[0] - cam_xy[0])
        centers_u = (boxes[:, 0] + boxes[:, 2]) / 2.0
        tile_yaw = yaw_of(obs.world_from_base) + obs.camera.relative_angle_of_pixel_column(centers_u)
        alignment = np.cos(wrap_angle(tile_yaw - to_lawn))
        return 0.2 + 0.6 * np.clip(alignment, 0.0, 1.0) ** 8

    def score_sectors(self, obs: Observation, n_sectors: int) -> NDArray[np.float64]:
        edges = sector_edges_rad(obs.camera.hfov_rad, n_sectors)
        angles = yaw_of(obs.world_from_base) + np.linspace(edges[:-1], edges[1:], 5, axis=1)  # (n, 5)
        ranges = np.linspace(1.0, 6.0, 11)
        offsets = np.stack([np.cos(angles)[..., None] * ranges, np.sin(angles)[..., None] * ranges], axis=-1)
        points = obs.world_from_base[:2, 3] + offsets  # (n, 5 rays, 11 ranges, 2)
        distance = np.linalg.norm(points - np.asarray(self.world.pond_center), axis=-1)
        blocked = (distance < self.world.pond_radius_m + ROBOT_RADIUS_M).any(axis=(1, 2))
        return self._noisy(np.where(blocked, 0.1, 0.9))


@dataclass(frozen=True, kw_only=True)
class DemoResult:
    """Outcome of a demo episode."""

    success: bool
    steps: int
    final_distance_m: float
    path_length_m: float
    entered_pond: bool
    modes: dict[str, int]
    perception_failures: int
    trajectory_xy: NDArray[np.float64]


def _control(guidance: Guidance, yaw_rad: float, dt_s: float) -> tuple[float, float]:
    """Bounded-rate heading tracker: (forward speed m/s, new yaw)."""
    target = guidance.turn_target_rad if guidance.turn_in_place else guidance.heading_rad
    error = 0.0 if target is None else float(wrap_angle(target - yaw_rad))
    turn = float(np.clip(error, -0.8 * dt_s, 0.8 * dt_s))
    speed = 0.0 if guidance.turn_in_place or guidance.heading_rad is None or abs(error) > 0.6 else 1.2
    return speed, yaw_rad + turn


def run_demo(
    *,
    seed: int = 0,
    max_steps: int = 600,
    config: TaricConfig | None = None,
    world: DemoWorld | None = None,
    verbose: bool = False,
) -> DemoResult:
    """Drive the robot from the origin to the goal; one perception + guidance step per second."""
    world = world or DemoWorld()
    rng = np.random.default_rng(seed)
    camera = PinholeCamera.from_hfov(640, 480, math.radians(90.0))
    navigator = TaricNavigator(
        config or TaricConfig.for_platform("scout_mini"), GeometricPerception(world, rng), camera, rng
    )
    navigator.reset(INSTRUCTION)
    x, y, yaw = 0.0, 0.0, 0.0
    rgb = np.zeros((camera.height, camera.width, 3), dtype=np.uint8)
    trajectory, entered_pond, dt_s = [(x, y)], False, 1.0
    goal_xy = np.asarray(world.goal_in_world[:2])
    for step in range(max_steps):
        base = pose_from_xy_yaw(x, y, yaw)
        obs = Observation(
            rgb=rgb,
            stamp_s=float(step),
            camera=camera,
            world_from_cam=forward_camera_pose(base, world.camera_height_m),
            world_from_base=base,
        )
        guidance = navigator.step(obs)
        speed, yaw = _control(guidance, yaw, dt_s)
        x, y = x + speed * dt_s * math.cos(yaw), y + speed * dt_s * math.sin(yaw)
        trajectory.append((x, y))
        entered_pond |= bool(world.in_pond(np.array([x, y])))
        distance = float(np.linalg.norm(goal_xy - (x, y)))
        if verbose and step % 10 == 0:
            heading = "none" if guidance.heading_rad is None else f"{math.degrees(guidance.heading_rad):6.1f}"
            print(
                f"t={step:4d}s pos=({x:7.1f},{y:6.1f}) d={distance:6.1f} m mode={guidance.mode:11s} "
                f"visible={int(guidance.visible)} heading={heading} deg"
            )
        if distance < 3.0 or entered_pond:
            break
    path = np.asarray(trajectory)
    return DemoResult(
        success=distance < 3.0 and not entered_pond,
        steps=step + 1,
        final_distance_m=distance,
        path_length_m=float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()),
        entered_pond=entered_pond,
        modes=dict(navigator.stats.modes),
        perception_failures=navigator.stats.perception_failures,
        trajectory_xy=path,
    )
