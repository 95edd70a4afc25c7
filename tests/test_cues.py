import math

import numpy as np
import pytest

from taric.config import CueConfig
from taric.cues import (
    box_centers,
    covering_box,
    exploration_cue,
    fuse_mid,
    fuse_pyramid,
    goal_cue,
    peakedness,
    pixel_bearing,
    pyramid_boxes,
    tile_boxes,
    top_k_tiles,
)
from taric.geometry import BASE_FROM_OPTICAL, PinholeCamera, yaw_to_rotation


def reference_fusion(s2x3, s4x6, s8x12):
    """A loop implementation of the EzReal rule, from docs/paper.md section 1, independently of cues.py."""
    s2x3, s4x6, s8x12 = (np.asarray(a, dtype=float) for a in (s2x3, s4x6, s8x12))
    mid = np.zeros((4, 6))
    for i in range(4):
        for j in range(6):
            children = [s8x12[2 * i + a, 2 * j + b] for a in (0, 1) for b in (0, 1)]
            gain = 1.5 ** min(max(np.std(children), 0.0), 1.0)
            mid[i, j] = s4x6[i, j] + gain * sum(sorted(children)[-2:])
    coarse = np.zeros((2, 3))
    for i in range(2):
        for j in range(3):
            children = [mid[2 * i + a, 2 * j + b] for a in (0, 1) for b in (0, 1)]
            gain = 1.5 ** min(max(np.std(children), 0.0), 1.0)
            coarse[i, j] = s2x3[i, j] + gain * max(children)
    return coarse, mid


def test_tile_boxes_partition_the_region() -> None:
    boxes = tile_boxes([10.0, 20.0, 330.0, 260.0], 2, 4)
    assert boxes.shape == (8, 4)
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    assert areas.sum() == pytest.approx(320.0 * 240.0)
    np.testing.assert_allclose(boxes[0], [10.0, 20.0, 90.0, 140.0])  # row-major, top-left first
    np.testing.assert_allclose(boxes[4], [10.0, 140.0, 90.0, 260.0])
    np.testing.assert_allclose(covering_box(boxes), [10.0, 20.0, 330.0, 260.0])


def test_tile_boxes_are_fresh_arrays_each_call() -> None:
    """The grids are memoised: a caller changing its array must not change the next caller's."""
    first = tile_boxes(np.array([0.0, 0.0, 640.0, 480.0]), 8, 12)
    expected = first.copy()
    first[:] = -1.0
    again = tile_boxes([0.0, 0.0, 640.0, 480.0], 8, 12)
    assert again.tolist() == expected.tolist() and again is not first
    assert again.flags.writeable


def test_tile_boxes_rejects_empty_region() -> None:
    with pytest.raises(ValueError, match="region"):
        tile_boxes([10.0, 0.0, 10.0, 5.0], 2, 2)


def test_top_k_is_stable_best_first() -> None:
    np.testing.assert_array_equal(top_k_tiles([0.1, 0.9, 0.5, 0.9], 3), [1, 3, 2])
    with pytest.raises(ValueError, match="k must be"):
        top_k_tiles([0.1, 0.2], 3)


def test_exploration_cue_region_covers_top_k_strips() -> None:
    boxes = tile_boxes([0.0, 0.0, 640.0, 480.0], 1, 4)
    cue = exploration_cue([0.2, 0.1, 0.8, 0.5], boxes, 2)
    np.testing.assert_array_equal(cue.top_indices, [2, 3])
    np.testing.assert_allclose(cue.region, [320.0, 0.0, 640.0, 480.0])
    np.testing.assert_allclose(cue.center_px, [400.0, 240.0])
    # non-adjacent strips: the covering box is contiguous
    cue = exploration_cue([0.9, 0.1, 0.2, 0.8], boxes, 2)
    np.testing.assert_allclose(cue.region, [0.0, 0.0, 640.0, 480.0])


@pytest.mark.parametrize("scores", [[0.1, 0.2, 0.3], [0.1, 0.2, 1.3, 0.0], [np.nan, 0.1, 0.1, 0.1]])
def test_exploration_cue_rejects_bad_scores(scores) -> None:
    boxes = tile_boxes([0.0, 0.0, 640.0, 480.0], 1, 4)
    with pytest.raises(ValueError, match="exploration tile scores"):
        exploration_cue(scores, boxes, 2)


def test_fusion_matches_reference_loops() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        s2, s4, s8 = rng.uniform(size=(2, 3)), rng.uniform(size=(4, 6)), rng.uniform(size=(8, 12))
        coarse, mid = reference_fusion(s2, s4, s8)
        np.testing.assert_allclose(fuse_pyramid(s2, s4, s8), coarse, atol=1e-12)
        np.testing.assert_allclose(fuse_mid(s4, s8), mid, atol=1e-12)
        np.testing.assert_allclose(fuse_pyramid(s2.ravel(), s4.ravel(), s8.ravel()), coarse, atol=1e-12)


def test_fusion_known_answer_flat_map() -> None:
    # Flat scores s: std 0, gain 1. Mid = s + 2s = 3s; coarse = s + 3s = 4s.
    coarse = fuse_pyramid(np.full(6, 0.25), np.full(24, 0.25), np.full(96, 0.25))
    np.testing.assert_allclose(coarse, np.full((2, 3), 1.0))


def test_fusion_rejects_wrong_shapes_and_ranges() -> None:
    with pytest.raises(ValueError, match="s4x6"):
        fuse_pyramid(np.zeros(6), np.zeros(23), np.zeros(96))
    with pytest.raises(ValueError, match="s8x12"):
        fuse_pyramid(np.zeros(6), np.zeros(24), np.full(96, 2.0))
    with pytest.raises(ValueError, match="s2x3"):
        fuse_pyramid(np.zeros((3, 2)), np.zeros(24), np.zeros(96))


def test_peakedness_known_answers() -> None:
    assert peakedness(np.full(6, 0.4)) == pytest.approx(1.0, abs=1e-5)
    assert peakedness([1.0, 0, 0, 0, 0, 0]) == pytest.approx(6.0, rel=1e-5)
    assert peakedness(np.zeros(6)) == 0.0
    with pytest.raises(ValueError, match="scores"):
        peakedness([np.nan, 1.0])


def single_peak_pyramid(fine_index: int, peak: float = 0.9, background: float = 0.05):
    """Scores of a goal inside one fine tile: that tile and its mid and coarse ancestors score ``peak``."""
    s8 = np.full((8, 12), background)
    row, col = divmod(fine_index, 12)
    s8[row, col] = peak
    s4 = np.full((4, 6), background)
    s4[row // 2, col // 2] = peak
    s2 = np.full((2, 3), background)
    s2[row // 4, col // 4] = peak
    return s2, s4, s8


def test_goal_cue_single_peak_is_visible_and_focuses_on_its_coarse_tile() -> None:
    region = np.array([320.0, 0.0, 640.0, 480.0])
    s2, s4, s8 = single_peak_pyramid(fine_index=5 * 12 + 9)  # fine row 5, col 9 -> coarse (1, 2)
    cue = goal_cue(s2, s4, s8, region, CueConfig(focus="coarse"))
    assert cue.visible and cue.ratio > 1.5
    coarse_boxes = pyramid_boxes(region)[0]
    np.testing.assert_allclose(cue.focus_px, box_centers(coarse_boxes[5])[0])
    fine = goal_cue(s2, s4, s8, region, CueConfig(focus="fine"))
    np.testing.assert_allclose(fine.focus_px, box_centers(pyramid_boxes(region)[2][5 * 12 + 9])[0])


def test_goal_cue_flat_map_is_not_visible() -> None:
    rng = np.random.default_rng(0)
    s2, s4, s8 = (0.3 + 0.02 * rng.standard_normal(n) for n in (6, 24, 96))
    cue = goal_cue(s2, s4, s8, [0.0, 0.0, 640.0, 480.0], CueConfig())
    assert not cue.visible
    assert cue.focus_px is None
    assert cue.ratio == pytest.approx(1.0, abs=0.1)


def test_visibility_gate_threshold_known_answers() -> None:
    # Only the coarse level differs between tiles. Mid and fine flat at 0.1: each fused mid cell is
    # 0.1 + 1.0 * (0.1 + 0.1) = 0.3 (std 0, gain 1), each fused coarse cell s + 1.0 * 0.3. With one
    # coarse cell at p and five at 0: r = (p + 0.3) / ((p + 6 * 0.3) / 6), and r = 1.5 at p = 0.2.
    flat_mid, flat_fine = np.full(24, 0.1), np.full(96, 0.1)
    region = [0.0, 0.0, 640.0, 480.0]

    def ratio_for(p: float) -> float:
        coarse = np.zeros(6)
        coarse[4] = p
        return goal_cue(coarse, flat_mid, flat_fine, region, CueConfig()).ratio

    p_star = 0.2
    assert ratio_for(p_star) == pytest.approx(1.5, rel=1e-5)
    below = goal_cue(np.eye(6)[4] * (p_star - 0.01), flat_mid, flat_fine, region, CueConfig())
    above = goal_cue(np.eye(6)[4] * (p_star + 0.01), flat_mid, flat_fine, region, CueConfig())
    assert not below.visible and below.focus_px is None
    assert above.visible and above.focus_px is not None
    assert not goal_cue(
        np.eye(6)[4] * (p_star + 0.01), flat_mid, flat_fine, region, CueConfig(tau_vis=2.0)
    ).visible


def test_pixel_bearing_world_yaw() -> None:
    camera = PinholeCamera.from_hfov(640, 480, math.radians(90.0))
    for yaw in (0.0, 1.0, -2.5):
        cam = np.eye(4)
        cam[:3, :3] = yaw_to_rotation(yaw) @ BASE_FROM_OPTICAL
        assert pixel_bearing(camera, cam, [320.0, 100.0]) == pytest.approx(yaw)
        assert pixel_bearing(camera, cam, [0.0, 240.0]) == pytest.approx(
            math.atan2(math.sin(yaw + math.pi / 4), math.cos(yaw + math.pi / 4))
        )


def test_apparent_goal_point_meets_the_ground_under_the_lowest_lit_tile_row() -> None:
    """Known answer: a level camera 0.8 m above flat ground, focal 320 px; a standing goal lights
    fine tiles (column 6 of 12, over the whole 640 x 480 image) from row 3 (v 180-240, above the
    horizon v = 240) down to its foot in row 5 (v 300-360), whose top edge's ray (at the column's
    centre, u = 346.7 px) meets the ground 0.8 * 320 / 60 = 4.267 m ahead (the farthest the foot can
    be) and 26.67 * 4.267 / 320 m right."""
    from taric.cues import apparent_goal_point
    from taric.geometry import forward_camera_pose, pose_from_xy_yaw

    camera = PinholeCamera.from_hfov(640, 480, math.radians(90.0))
    cam = forward_camera_pose(pose_from_xy_yaw(10.0, 5.0, 0.0, z_m=2.0), 0.8)
    region = np.array([0.0, 0.0, 640.0, 480.0])

    def point(scores, camera_pose=cam, ground_z_m=2.0):
        return apparent_goal_point(scores.ravel(), region, camera, camera_pose, ground_z_m, 0.5)

    scores = np.zeros((8, 12))
    scores[3:6, 6] = 0.9
    scores[1:3, 3] = 0.9  # a thing above the horizon (its foot too): not where the goal stands
    forward = 0.8 * 320.0 / 60.0
    np.testing.assert_allclose(
        point(scores), [10.0 + forward, 5.0 - (6.5 * 640 / 12 - 320.0) * forward / 320.0]
    )
    # the same tiles with the robot turned: the point turns with it
    turned = point(scores, forward_camera_pose(pose_from_xy_yaw(10.0, 5.0, 0.5, 2.0), 0.8))
    assert math.dist(turned, (10.0, 5.0)) == pytest.approx(math.dist(point(scores), (10.0, 5.0)))
    assert point(scores, ground_z_m=2.9) is None  # ground above the camera
    ground = np.zeros((8, 12))
    ground[4:, :8] = 0.95  # a lit patch of ground that shares a word: below the horizon only
    assert point(ground) is None
    broken = scores.copy()
    broken[4, 6] = 0.4  # a single unlit tile in the run: it still stands
    np.testing.assert_allclose(point(broken), point(scores))
    broken[3, 6] = 0.4  # two: the run from the foot stays below the horizon
    assert point(broken) is None
    assert point(np.zeros((8, 12))) is None
    close = scores.copy()
    close[3:7, 7] = 0.6  # another column's foot in row 6 (v 360-420): 0.8 * 320 / 120 ahead
    assert point(close)[0] == pytest.approx(10.0 + 0.8 * 320.0 / 120.0)
    close[7, 7] = 0.6  # lit down to the bottom row: no foot seen there, column 6 stands
    np.testing.assert_allclose(point(close), point(scores))
