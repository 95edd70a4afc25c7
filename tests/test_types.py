import math

import numpy as np
import pytest

from conftest import CAMERA, make_obs
from taric.types import Observation, Phrases, check_scores


def test_phrases_validate() -> None:
    assert Phrases(goal="red library entrance", exploration="").exploration == ""
    with pytest.raises(ValueError, match="goal"):
        Phrases(goal="  ", exploration="lawn")
    with pytest.raises(TypeError, match="exploration"):
        Phrases(goal="library", exploration=None)  # type: ignore[arg-type]


def test_observation_validates_image_and_poses() -> None:
    good = make_obs(1.0, 2.0, 0.3)
    rgb = np.zeros((480, 640, 3), dtype=np.uint8)
    kwargs = dict(
        rgb=rgb,
        stamp_s=0.0,
        camera=CAMERA,
        world_from_cam=good.world_from_cam,
        world_from_base=good.world_from_base,
    )
    with pytest.raises(ValueError, match="rgb must have shape"):
        Observation(**{**kwargs, "rgb": np.zeros((240, 320, 3), dtype=np.uint8)})
    with pytest.raises(ValueError, match="uint8"):
        Observation(**{**kwargs, "rgb": rgb.astype(np.float32)})
    with pytest.raises(ValueError, match="stamp_s"):
        Observation(**{**kwargs, "stamp_s": math.nan})
    with pytest.raises(ValueError, match="world_from_cam"):
        Observation(**{**kwargs, "world_from_cam": 2.0 * np.eye(4)})
    with pytest.raises(ValueError, match="world_from_base"):
        Observation(**{**kwargs, "world_from_base": np.eye(3)})
    with pytest.raises(TypeError, match="camera"):
        Observation(**{**kwargs, "camera": "640x480"})


def test_observation_owns_its_poses() -> None:
    buffer = make_obs(1.0, 2.0, 0.3).world_from_cam.copy()
    obs = Observation(
        rgb=np.zeros((480, 640, 3), dtype=np.uint8),
        stamp_s=0.0,
        camera=CAMERA,
        world_from_cam=buffer,
        world_from_base=np.eye(4),
    )
    buffer[:3, 3] = 99.0  # a runtime reusing its pose buffer must not rewrite the capture pose
    assert obs.world_from_cam[0, 3] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="read-only"):
        obs.world_from_cam[0, 3] = 5.0


@pytest.mark.parametrize(
    ("scores", "match"),
    [
        ([0.1, 0.2], "shape"),
        ([0.1, 0.2, -0.1], r"\[0, 1\]"),
        ([0.1, math.inf, 0.2], "finite"),
        ([math.nan, 0.5, 0.2], "finite"),
        ([2.0, math.nan, -1.0], "finite"),  # not finite is named before out of range
        ([0.1, 0.2, 1.0 + 1e-12], r"\[0, 1\]"),
        (["a", "b", "c"], "numeric"),
    ],
)
def test_check_scores_rejects(scores, match) -> None:
    with pytest.raises(ValueError, match=match):
        check_scores(scores, 3, "tile scores")


def test_check_scores_accepts_and_converts() -> None:
    assert check_scores([-0.0, 1.0], 2).tolist() == [0.0, 1.0]
    assert check_scores([], 0).shape == (0,)
    out = check_scores(["0.5", 1, 0.0], 3)
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, [0.5, 1.0, 0.0])
