import math

import numpy as np
import pytest

from taric.config import TraversabilityConfig
from taric.geometry import BASE_FROM_OPTICAL, PinholeCamera, pose_from_xy_yaw
from taric.traversability import (
    DetourGrounding,
    TraversabilityProfile,
    ground_bearing,
    sector_centers_rad,
    sector_columns_px,
    sector_edges_rad,
    sector_index,
)

HFOV = math.radians(90.0)
CENTERS = sector_centers_rad(HFOV, 10)


def test_sector_centers_leftmost_first_equal_widths() -> None:
    np.testing.assert_allclose(np.degrees(CENTERS), np.arange(40.5, -45.0, -9.0))
    np.testing.assert_allclose(np.diff(sector_edges_rad(HFOV, 10)), -HFOV / 10)


def test_sector_index() -> None:
    assert sector_index(math.radians(44.0), HFOV, 10) == 0
    assert sector_index(math.radians(-44.0), HFOV, 10) == 9
    assert sector_index(0.001, HFOV, 10) == 4
    assert sector_index(math.radians(46.0), HFOV, 10) is None
    for i, center in enumerate(CENTERS):
        assert sector_index(center, HFOV, 10) == i


def test_sector_columns_cover_the_image_in_order() -> None:
    camera = PinholeCamera.from_hfov(640, 480, HFOV)
    columns = sector_columns_px(camera, 10)
    assert columns[0, 0] == pytest.approx(0.0)
    assert columns[-1, 1] == pytest.approx(640.0)
    np.testing.assert_allclose(columns[1:, 0], columns[:-1, 1])
    widths = columns[:, 1] - columns[:, 0]
    assert widths[4] < widths[0]  # equal angles: centre sectors are narrower in pixels
    np.testing.assert_allclose(widths, widths[::-1])


def test_ema_and_std_known_answer() -> None:
    profile = TraversabilityProfile(3, TraversabilityConfig(n_sectors=3, beta=0.5, std_window=2))
    profile.update([1.0, 0.0, 0.5])
    np.testing.assert_allclose(profile.mean, [1.0, 0.0, 0.5])
    np.testing.assert_allclose(profile.std, 0.0)
    profile.update([0.0, 1.0, 0.5])
    np.testing.assert_allclose(profile.mean, [0.5, 0.5, 0.5])
    np.testing.assert_allclose(profile.std, [0.5, 0.5, 0.0])
    profile.update([0.0, 1.0, 0.5])  # window of 2: the first vector has left it
    np.testing.assert_allclose(profile.mean, [0.25, 0.75, 0.5])
    np.testing.assert_allclose(profile.std, 0.0)


def test_std_follows_every_update_and_reset() -> None:
    """sigma is computed once per history (it is read every guidance step), never stale."""
    profile = TraversabilityProfile(10)
    rng = np.random.default_rng(0)
    scores = rng.uniform(0.0, 1.0, (6, 10))
    for k, row in enumerate(scores):
        profile.update(row)
        window = scores[max(0, k - profile.config.std_window + 1) : k + 1]
        expected = np.std(window, axis=0) if k >= 1 else np.zeros(10)
        assert profile.std.tolist() == expected.tolist()
        risk = profile.mean - profile.config.lam * expected >= profile.config.tau_trav
        assert profile.traversable_mask().tolist() == risk.tolist()
    copy = profile.std
    copy[:] = 5.0  # a copy: the profile is unchanged
    assert profile.std.max() < 1.0
    profile.reset()
    assert profile.std.tolist() == [0.0] * 10 and not profile.traversable_mask().any()


def test_traversable_mask_is_risk_aware() -> None:
    config = TraversabilityConfig(n_sectors=2, tau_trav=0.7, lam=1.0)
    profile = TraversabilityProfile(2, config)
    assert not profile.traversable_mask().any()  # nothing known yet
    profile.update([0.8, 1.0])
    profile.update([0.8, 0.6])
    # sector 0: mu 0.8, sigma 0 -> traversable; sector 1: mu 0.8, sigma 0.2 -> 0.6 < 0.7
    np.testing.assert_array_equal(profile.traversable_mask(), [True, False])
    np.testing.assert_array_equal(profile.traversable_mask(lam=0.0), [True, True])
    np.testing.assert_array_equal(profile.traversable_mask(tau_trav=0.5), [True, True])
    profile.reset()
    assert profile.n_updates == 0 and not profile.traversable_mask().any()


@pytest.mark.parametrize(
    ("scores", "match"),
    [
        ([0.5] * 9, "shape"),
        ([0.5] * 9 + [1.2], r"\[0, 1\]"),
        ([0.5] * 9 + [math.nan], "finite"),
        (["a"] * 10, "numeric"),
    ],
)
def test_update_rejects_bad_scores(scores, match) -> None:
    profile = TraversabilityProfile(10, TraversabilityConfig())
    with pytest.raises(ValueError, match=match):
        profile.update(scores)


def test_profile_rejects_mismatched_config() -> None:
    with pytest.raises(ValueError, match="n_sectors"):
        TraversabilityProfile(8, TraversabilityConfig(n_sectors=10))


def test_ground_keeps_traversable_bearing() -> None:
    mask = np.ones(10, dtype=bool)
    assert ground_bearing(0.123, CENTERS, mask) == 0.123


def test_ground_snaps_to_closest_traversable_sector() -> None:
    mask = np.zeros(10, dtype=bool)
    mask[[1, 7]] = True  # centres 31.5 and -22.5 deg
    assert ground_bearing(math.radians(-2.0), CENTERS, mask) == pytest.approx(math.radians(-22.5))
    assert ground_bearing(math.radians(20.0), CENTERS, mask) == pytest.approx(math.radians(31.5))


def test_ground_tie_goes_to_sector_nearer_straight_ahead() -> None:
    mask = np.zeros(10, dtype=bool)
    mask[[2, 4]] = True  # 22.5 and 4.5 deg; bearing 13.5 is 9 deg from each
    assert ground_bearing(math.radians(13.5), CENTERS, mask) == pytest.approx(math.radians(4.5))


def test_ground_within_cone_and_none_when_nothing_qualifies() -> None:
    mask = np.zeros(10, dtype=bool)
    mask[9] = True  # -40.5 deg
    bearing = math.radians(0.0)
    assert ground_bearing(bearing, CENTERS, mask, cone_half_angle_rad=math.radians(15.0)) is None
    assert ground_bearing(bearing, CENTERS, mask, cone_half_angle_rad=math.radians(45.0)) == pytest.approx(
        math.radians(-40.5)
    )
    assert ground_bearing(bearing, CENTERS, np.zeros(10, dtype=bool)) is None


def test_ground_out_of_view_bearing_snaps_to_nearest_edge() -> None:
    mask = np.ones(10, dtype=bool)
    assert ground_bearing(math.radians(80.0), CENTERS, mask) == pytest.approx(math.radians(40.5))
    assert ground_bearing(math.radians(-170.0), CENTERS, mask) == pytest.approx(math.radians(-40.5))


def test_ground_single_sector_needs_its_width() -> None:
    assert ground_bearing(0.1, [0.0], [True], sector_width_rad=HFOV) == 0.1
    assert ground_bearing(math.radians(170.0), [0.0], [True], sector_width_rad=HFOV) == 0.0
    with pytest.raises(ValueError, match="sector_width_rad"):
        ground_bearing(0.1, [0.0], [True])


def test_ground_mask_must_be_boolean() -> None:
    assert ground_bearing(0.0, CENTERS, np.ones(10, dtype=int)) == 0.0
    with pytest.raises(ValueError, match="traversable must be booleans"):
        ground_bearing(0.0, CENTERS, np.full(10, 0.3))


def test_ground_validates() -> None:
    with pytest.raises(ValueError, match="equal length"):
        ground_bearing(0.0, CENTERS, np.ones(9, dtype=bool))
    with pytest.raises(ValueError, match="bearing_rad"):
        ground_bearing(math.nan, CENTERS, np.ones(10, dtype=bool))
    with pytest.raises(ValueError, match="cone_half_angle_rad"):
        ground_bearing(0.0, CENTERS, np.ones(10, dtype=bool), cone_half_angle_rad=-0.1)


def test_update_facing_restarts_the_history_once_the_camera_turned_past_the_limit() -> None:
    profile = TraversabilityProfile(10)
    limit = math.radians(9.0)
    profile.update_facing(np.full(10, 0.9), 0.0, limit)
    profile.update_facing(np.full(10, 0.8), math.radians(5.0), limit)
    assert profile.n_updates == 2
    profile.update_facing(np.full(10, 0.7), math.radians(8.0), limit)  # 8 deg from the start
    assert profile.n_updates == 3
    profile.update_facing(np.full(10, 0.6), math.radians(10.0), limit)  # turns add up: 10 > 9
    assert profile.n_updates == 1 and profile.mean == pytest.approx(np.full(10, 0.6))
    profile.update_facing(None, math.radians(30.0), limit)  # failed scores in a turned frame
    assert profile.n_updates == 0 and not profile.traversable_mask().any()
    profile.update_facing(np.full(10, 0.5), math.radians(30.0), limit)  # a new anchor
    profile.update_facing(np.full(10, 0.5), math.radians(35.0), limit)
    assert profile.n_updates == 2


# -- DetourGrounding ------------------------------------------------------------------------------

HFOV = math.radians(90.0)


def facing(yaw_rad: float) -> np.ndarray:
    """world_from_cam of a level camera at the origin looking along ``yaw_rad``."""
    pose = pose_from_xy_yaw(0.0, 0.0, yaw_rad, 1.0)
    pose[:3, :3] = pose[:3, :3] @ BASE_FROM_OPTICAL
    return pose


def test_detour_grounding_turns_to_an_out_of_view_bearing_unless_a_detour_is_latched() -> None:
    grounding = DetourGrounding(HFOV)
    cam = facing(0.0)
    assert grounding.ground(math.radians(100.0), cam, lambda rel: rel) == (
        math.radians(100.0),
        True,
        math.radians(100.0),
    )
    grounding.latch(-0.1)
    assert grounding.side == -1.0
    heading, turn, target = grounding.ground(math.radians(100.0), cam, lambda rel: math.radians(30.0))
    assert (heading, turn, target) == (pytest.approx(math.radians(30.0)), False, None)
    assert grounding.side == -1.0  # an out-of-view bearing never ends the detour


def test_detour_grounding_failure_latches_the_bearing_side_and_turns_one_field_of_view() -> None:
    grounding = DetourGrounding(HFOV)
    cam = facing(math.radians(10.0))
    assert grounding.ground(math.radians(30.0), cam, lambda rel: None, soft=True) == (None, False, None)
    assert grounding.side is None  # a soft failure leaves the fallback to the caller
    heading, turn, target = grounding.ground(math.radians(30.0), cam, lambda rel: None)
    assert heading is None and turn and target == pytest.approx(math.radians(100.0))  # left side
    assert grounding.side == 1.0
    grounding.latch(-1.0)  # a latched side stays
    assert grounding.side == 1.0


def test_detour_ends_on_a_bearing_in_view_taken_as_it_is_unless_told_not_to() -> None:
    grounding = DetourGrounding(HFOV)
    cam = facing(0.0)
    grounding.latch(0.2)
    grounding.ground(0.2, cam, lambda rel: 0.3)  # snapped: the detour goes on
    assert grounding.side == 1.0
    grounding.ground(0.2, cam, lambda rel: rel, may_end_detour=False)
    assert grounding.side == 1.0
    heading, turn, _ = grounding.ground(0.2, cam, lambda rel: rel)
    assert heading == pytest.approx(0.2) and not turn and grounding.side is None
    grounding.latch(0.2)
    grounding.reset()
    assert grounding.side is None


def test_detour_grounding_without_a_selector_uses_the_bearing_as_the_heading() -> None:
    grounding = DetourGrounding(HFOV)
    assert grounding.ground(0.3, facing(0.0), None) == (0.3, False, None)
    assert grounding.ground(math.radians(120.0), facing(0.0), None)[1]  # out of view: still a turn


@pytest.mark.parametrize("hfov", [0.0, -1.0, 2.0 * math.pi, math.nan])
def test_detour_grounding_rejects_a_bad_field_of_view(hfov: float) -> None:
    with pytest.raises(ValueError, match="hfov_rad"):
        DetourGrounding(hfov)
