"""Shared test fixtures: a camera, poses, and a scripted perception driven by true geometry."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from taric.geometry import PinholeCamera, forward_camera_pose, invert_pose, pose_from_xy_yaw, transform_points
from taric.perception.base import Perception
from taric.sim.world import NO_OBJECT, Terrain, World, WorldObject
from taric.types import Observation, Phrases

CAMERA = PinholeCamera.from_hfov(640, 480, math.radians(90.0))
CAMERA_HEIGHT_M = 1.0


def make_obs(
    x: float, y: float, yaw: float, stamp_s: float = 0.0, camera: PinholeCamera = CAMERA
) -> Observation:
    """An observation of a level camera 1 m above a planar base pose."""
    base = pose_from_xy_yaw(x, y, yaw)
    rgb = np.zeros((camera.height, camera.width, 3), dtype=np.uint8)
    return Observation(
        rgb=rgb,
        stamp_s=stamp_s,
        camera=camera,
        world_from_cam=forward_camera_pose(base, CAMERA_HEIGHT_M),
        world_from_base=base,
    )


@dataclass
class ScriptedPerception(Perception):
    """Perception whose replies a test sets: the goal shows where it really projects when
    ``goal_visible``; exploration tiles and sectors return the scripted arrays; ``fail`` makes the
    named parts raise, ``malformed`` makes them return a wrong-length reply."""

    goal_in_world: np.ndarray = field(default_factory=lambda: np.array([40.0, 20.0, 1.0]))
    goal_visible: bool = False
    goal_height_m: float = 0.0
    """> 0: the goal stands from ``goal_in_world`` up this far, and lights every tile its vertical
    segment crosses (a standing object); 0: a point that lights the tile it projects into."""
    exploration_scores: np.ndarray = field(default_factory=lambda: np.array([0.2, 0.9, 0.3, 0.1]))
    sector_scores: np.ndarray = field(default_factory=lambda: np.full(10, 0.9))
    fail: set[str] = field(default_factory=set)
    malformed: set[str] = field(default_factory=set)
    calls: list[str] = field(default_factory=list)

    def parse_instruction(self, instruction: str) -> Phrases:
        if "parse" in self.fail:
            raise RuntimeError("model down")
        return Phrases(goal="red library entrance", exploration="path along the lawn")

    def score_tiles(self, obs: Observation, boxes_px: np.ndarray, phrase: str) -> np.ndarray:
        part = "goal" if phrase == "red library entrance" else "exploration"
        self.calls.append(part)
        if part in self.fail:
            raise TimeoutError(f"{part} timed out")
        if part in self.malformed:
            return np.full(len(boxes_px) - 1, 0.5)
        if part == "exploration":
            return np.asarray(self.exploration_scores, dtype=float)
        scores = np.full(len(boxes_px), 0.05)
        if self.goal_visible:
            pixel, in_front = obs.camera.project(
                transform_points(invert_pose(obs.world_from_cam), self.goal_in_world)
            )
            top = pixel
            if self.goal_height_m > 0.0:
                top, _ = obs.camera.project(
                    transform_points(
                        invert_pose(obs.world_from_cam),
                        self.goal_in_world + np.array([0.0, 0.0, self.goal_height_m]),
                    )
                )
            if in_front:
                inside = (
                    (boxes_px[:, 0] <= pixel[0])
                    & (pixel[0] < boxes_px[:, 2])
                    & (boxes_px[:, 1] <= max(pixel[1], top[1]))
                    & (min(pixel[1], top[1]) < boxes_px[:, 3])
                )
                scores[inside] = 0.9
        return scores

    def score_sectors(self, obs: Observation, n_sectors: int) -> np.ndarray:
        self.calls.append("sectors")
        if "sectors" in self.fail:
            raise ConnectionError("sectors failed")
        if "sectors" in self.malformed:
            return np.array([math.nan] * n_sectors)
        return np.asarray(self.sector_scores, dtype=float)


@pytest.fixture
def camera() -> PinholeCamera:
    return CAMERA


def paved_test_world() -> World:
    """300 m x 120 m of pavement with a 3 m red door at (250, 60) in the west face of a 12 x 12 x 10 m
    library (the door's host, ``part_of``), a lake in the south-east."""
    shape = (240, 600)
    terrain = np.full(shape, Terrain.PAVED, dtype=np.uint8)
    top = np.zeros(shape, np.float32)
    object_id = np.full(shape, NO_OBJECT, np.int32)
    terrain[118:122, 500:504] = Terrain.BUILDING
    top[118:122, 500:504] = 3.0
    object_id[118:122, 500:504] = 0
    terrain[108:132, 504:528] = Terrain.BUILDING  # the library behind the door: x 252-264 m, y 54-66 m
    top[108:132, 504:528] = 10.0
    object_id[108:132, 504:528] = 1
    terrain[:40, 300:] = Terrain.WATER
    door = WorldObject(
        "red library entrance",
        "poi",
        (251.0, 60.0, 1.5),
        (220, 30, 30),
        ("red", "library", "entrance"),
        part_of=1,
    )
    library = WorldObject("library", "building", (258.0, 60.0, 5.0), (190, 170, 150), ("library",))
    return World(
        name="test",
        seed=0,
        cell_m=0.5,
        origin_m=(0.0, 0.0),
        terrain=terrain,
        ground_m=np.zeros(shape, np.float32),
        top_m=top,
        object_id=object_id,
        objects=[door, library],
    )
