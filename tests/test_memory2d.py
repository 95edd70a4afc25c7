import math

import numpy as np
import pytest

from conftest import CAMERA, make_obs
from taric.geometry import pose_from_xy_yaw
from taric.memory2d import RobotCentricMemory


def test_direction_follows_rotation_but_not_translation() -> None:
    memory = RobotCentricMemory(CAMERA)
    assert not memory.initialized and memory.bearing_for(pose_from_xy_yaw(0, 0, 0)) is None
    obs = make_obs(0.0, 0.0, 0.5)
    left_px = np.array([CAMERA.column_of_relative_angle(0.2), 240.0])
    memory.observe(left_px, obs.world_from_cam, obs.world_from_base)
    assert memory.initialized and memory.uncertainty == 0.0 and memory.mean is None
    assert memory.bearing_for(obs.world_from_base) == pytest.approx(0.7)
    # robot-centric: the stored offset turns with the robot and ignores where it has driven
    assert memory.bearing_for(pose_from_xy_yaw(50.0, -20.0, 1.5)) == pytest.approx(1.7)
    memory.reset()
    assert not memory.initialized


def test_observe_validates() -> None:
    memory = RobotCentricMemory(CAMERA)
    obs = make_obs(0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="focus_px"):
        memory.observe([1.0, 2.0, 3.0], obs.world_from_cam, obs.world_from_base)
    with pytest.raises(ValueError, match="world_from_base"):
        memory.observe([1.0, 2.0], obs.world_from_cam, np.full((4, 4), math.nan))
