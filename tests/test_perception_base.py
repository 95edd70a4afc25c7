import numpy as np
import pytest

from conftest import make_obs
from taric.cues import pyramid_boxes
from taric.perception import Perception, Phrases


class CentreDistance(Perception):
    """Scores a box by how close its centre is to the image centre; records what it was asked."""

    def __init__(self) -> None:
        self.asked: list[np.ndarray] = []

    def parse_instruction(self, instruction: str) -> Phrases:
        return Phrases(goal=instruction, exploration=instruction)

    def score_tiles(self, obs, boxes_px, phrase):
        self.asked.append(np.asarray(boxes_px))
        centres = (boxes_px[:, :2] + boxes_px[:, 2:]) / 2.0
        return 1.0 / (1.0 + np.linalg.norm(centres - [320.0, 240.0], axis=1) / 100.0)

    def score_sectors(self, obs, n_sectors):
        return np.ones(n_sectors)


def test_default_score_pyramid_asks_once_and_splits_levels() -> None:
    perception = CentreDistance()
    region = np.array([160.0, 0.0, 480.0, 480.0])
    coarse, mid, fine = perception.score_pyramid(make_obs(0, 0, 0), region, "library")
    assert len(perception.asked) == 1
    np.testing.assert_allclose(perception.asked[0], np.concatenate(pyramid_boxes(region)))
    assert (coarse.shape, mid.shape, fine.shape) == ((6,), (24,), (96,))
    expected = [perception.score_tiles(None, level, "") for level in pyramid_boxes(region)]
    for got, want in zip((coarse, mid, fine), expected, strict=True):
        np.testing.assert_allclose(got, want)


def test_perception_is_abstract() -> None:
    with pytest.raises(TypeError):
        Perception()  # type: ignore[abstract]


def test_backends_say_whether_they_read_the_colour_image() -> None:
    from taric.perception.vlm import VLMPerception
    from taric.sim.perception import SimPerception

    assert Perception.reads_rgb is True and VLMPerception.reads_rgb is True  # a VLM sees the image
    assert SimPerception.reads_rgb is False  # reads obs.extras["frame"] labels only
