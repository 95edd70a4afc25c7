"""The baselines' mechanisms by known answers: StreamVLN-style's world-frame history and goal
triangulation, GeNIE-style's branch choice, EzReal-native's whole-image coarse columns and
keyframe memory, NoMaD-native's fresh draws (scripted perception results, answers by hand)."""

import itertools
import math

import numpy as np
import pytest

from conftest import CAMERA, ScriptedPerception, make_obs
from taric.config import TaricConfig
from taric.cues import image_box, tile_boxes
from taric.navigator import PerceptionResult
from taric.policies import METHODS, REFERENCES
from taric.policies.baselines import (
    EzRealNativeConfig,
    EzRealNativePolicy,
    HistoryEntry,
    StreamVLNStyleConfig,
    StreamVLNStylePolicy,
    sector_branches,
)
from test_policies import (
    CENTERS_DEG,
    EXPLORATION_REL,
    INSTRUCTION,
    fine_rel,
    frame,
    policy,
)

GOAL_XY = np.array([40.0, 20.0])  # ScriptedPerception's goal
HALF_FINE_TILE_RAD = math.atan((320.0 / 12) / 2 / 320.0)  # a fine tile's half width at the centre


def streamvln(style: StreamVLNStyleConfig) -> StreamVLNStylePolicy:
    p = StreamVLNStylePolicy(
        "streamvln-style",
        TaricConfig.for_platform("scout_mini"),
        ScriptedPerception(),
        np.random.default_rng(0),
        style,
    )
    p.reset(INSTRUCTION)
    p.perceive(make_obs(0.0, 0.0, 0.0))
    return p


def unit(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw), math.sin(yaw)])


# -- StreamVLN-style: world-frame window + memory frames ------------------------------------------


def test_streamvln_style_steers_at_a_goal_visible_every_frame_without_swinging() -> None:
    """The robot moves and turns both ways; each step's bearing is that frame's own goal bearing,
    within half a fine tile of the true direction to the goal (no overshoot from the history)."""
    perception = ScriptedPerception(goal_visible=True)
    p = policy("streamvln-style", perception=perception)
    poses = [(0.0, 0.0, 0.3), (3.0, 1.0, 0.6), (6.0, 2.5, 0.2), (9.0, 2.0, 0.55), (12.0, 5.0, 0.25)]
    for i, (x, y, yaw) in enumerate(poses):
        obs = make_obs(x, y, yaw, stamp_s=float(i))
        result = p.perceive(obs)
        g = p.update(result)
        truth = math.atan2(GOAL_XY[1] - y, GOAL_XY[0] - x)
        assert (g.mode, g.visible) == ("goal", True)
        assert g.bearing_rad == pytest.approx(p.read_cues(result).goal_bearing_rad)
        assert abs(g.bearing_rad - truth) <= HALF_FINE_TILE_RAD + 1e-9, i
        assert g.heading_rad == pytest.approx(g.bearing_rad)  # all traversable, in view
    assert len(p.history) == len(poses) and all(entry.goal for entry in p.history)


def test_streamvln_style_triangulates_a_lost_goal_from_two_sightings() -> None:
    p = policy("streamvln-style")
    b1, b2 = fine_rel(5), 0.3 + fine_rel(2)  # 2.39 deg from (0, 0); 33.45 deg from (10, -10)
    assert p.update(frame(goal_tiles=[(3, 5)])).bearing_rad == pytest.approx(b1)
    assert p.update(frame(10.0, -10.0, 0.3, goal_tiles=[(3, 2)], stamp_s=1.0)).bearing_rad == pytest.approx(
        b2
    )
    # the intersection of the two rays, by hand: p1 + t1 u1 = p2 + t2 u2
    t1, _ = np.linalg.solve(np.stack([unit(b1), -unit(b2)], axis=1), np.array([10.0, -10.0]))
    goal = t1 * unit(b1)
    np.testing.assert_allclose(p.goal_point_estimate, goal)
    g = p.update(frame(20.0, 0.0, 0.2, stamp_s=2.0))  # lost; a third position
    expected = math.atan2(goal[1] - 0.0, goal[0] - 20.0)
    assert g.mode == "memory" and g.bearing_rad == pytest.approx(expected)  # 9.3 deg
    assert g.heading_rad == pytest.approx(expected)
    # the history is in the world frame: a turn of the robot changes nothing of the estimate
    g = p.update(frame(20.0, 0.0, -0.2, stamp_s=3.0))
    assert g.bearing_rad == pytest.approx(expected)
    assert [e.goal for e in p.history] == [True, True, False, False]
    assert p.history[1] == HistoryEntry(
        index=1, x_m=10.0, y_m=-10.0, yaw_rad=pytest.approx(0.3), bearing_rad=pytest.approx(b2), goal=True
    )


def test_streamvln_style_falls_back_to_the_recency_weighted_mean_for_near_parallel_rays() -> None:
    p = policy("streamvln-style")
    a1, a2 = fine_rel(5), fine_rel(6)  # 4.8 deg apart: below the 10 deg conditioning threshold
    p.update(frame(goal_tiles=[(3, 5)]))
    p.update(frame(0.0, 1.0, goal_tiles=[(3, 6)], stamp_s=1.0))
    assert p.goal_point_estimate is None
    mean = 0.8 * unit(a1) + unit(a2)  # recency_decay 0.8 per frame of age
    expected = math.atan2(mean[1], mean[0])
    g = p.update(frame(5.0, 0.0, 0.3, stamp_s=2.0))  # moved and turned: a world direction is kept
    assert g.mode == "memory" and g.bearing_rad == pytest.approx(expected)
    # unweighted (recency_decay 1): the plain circular mean
    q = streamvln(StreamVLNStyleConfig(recency_decay=1.0))
    q.update(frame(goal_tiles=[(3, 5)]))
    q.update(frame(0.0, 1.0, goal_tiles=[(3, 6)], stamp_s=1.0))
    assert q.update(frame(stamp_s=2.0)).bearing_rad == pytest.approx((a1 + a2) / 2)


def test_streamvln_style_rays_that_diverge_are_not_intersected() -> None:
    """Two rays 67 deg apart that point away from each other: their lines meet behind both."""
    p = policy("streamvln-style")
    p.update(frame(0.0, 10.0, 0.3, goal_tiles=[(3, 2)]))  # 33.4 deg from the northern position
    p.update(frame(0.0, 0.0, -0.3, goal_tiles=[(3, 9)], stamp_s=1.0))  # -33.4 deg from the southern
    assert p.goal_point_estimate is None
    assert p.update(frame(stamp_s=2.0)).mode == "memory"


def test_streamvln_style_window_and_memory_are_bounded_and_deterministic() -> None:
    def run() -> StreamVLNStylePolicy:
        p = policy("streamvln-style")
        for i in range(100):
            p.update(frame(x=0.1 * i, goal_tiles=[(3, 5)] if i == 20 else [], stamp_s=float(i)))
        return p

    p = run()
    history = p.history
    assert len(history) == 32 + 8
    evicted = 100 - 32  # frames 0..67, sampled at i * 68 // 8
    assert [e.index for e in history[:8]] == [i * evicted // 8 for i in range(8)]
    assert [e.index for e in history[:8]] == [0, 8, 17, 25, 34, 42, 51, 59]
    assert [e.index for e in history[8:]] == list(range(68, 100))
    assert history == run().history
    # the goal sighting of frame 20 is neither in the window nor a sampled memory frame: forgotten
    g = p.guide(make_obs(9.9, 0.0, 0.0).world_from_base)
    assert g.mode == "exploration" and g.bearing_rad == pytest.approx(EXPLORATION_REL)


def test_streamvln_style_memory_frames_keep_an_old_sighting_while_it_is_sampled() -> None:
    p = streamvln(StreamVLNStyleConfig(window=2, memory_frames=2))
    p.update(frame(goal_tiles=[(3, 5)]))  # frame 0: the goal
    modes = [p.update(frame(x=float(i), stamp_s=float(i))).mode for i in range(1, 8)]
    # evicted frame 0 stays sampled (index 0 of every sample): memory throughout
    assert modes == ["memory"] * 7
    assert [e.index for e in p.history] == [0, 3, 6, 7]  # evicted 0..5, sampled at 0 and 3
    q = streamvln(StreamVLNStyleConfig(window=2, memory_frames=2))
    q.update(frame())
    q.update(frame(goal_tiles=[(3, 5)], stamp_s=1.0))  # frame 1: the goal
    modes = [q.update(frame(x=float(i), stamp_s=float(i))).mode for i in range(2, 6)]
    # evicted 0,1 -> sample (0, 1); 0..2 -> (0, 1); 0..3 -> (0, 2): frame 1 is no longer sampled
    assert modes == ["memory", "memory", "memory", "exploration"]


def test_streamvln_style_config_is_checked() -> None:
    for bad in (
        {"window": 0},
        {"window": 2.0},
        {"memory_frames": -1},
        {"memory_frames": True},
        {"min_ray_spread_rad": 0.0},
        {"min_ray_spread_rad": 2.0},
        {"recency_decay": 0.0},
        {"recency_decay": 1.5},
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            StreamVLNStyleConfig(**bad)
    p = streamvln(StreamVLNStyleConfig(window=3, memory_frames=0))
    for i in range(5):
        p.update(frame(stamp_s=float(i)))
    assert [e.index for e in p.history] == [2, 3, 4]
    p.reset(INSTRUCTION)
    assert p.history == () and p.goal_point_estimate is None


# -- GeNIE-style: the branch nearest the bearing, its safest sector ----------------------------------


def test_sector_branches_are_the_runs_of_traversable_sectors() -> None:
    mask = np.array([True, True, False, True, False, False, True, True, True, False])
    assert sector_branches(mask) == [(0, 2), (3, 4), (6, 9)]
    assert sector_branches(np.ones(4, bool)) == [(0, 4)]
    assert sector_branches(np.zeros(4, bool)) == []


def test_genie_style_takes_the_safest_sector_of_the_branch_nearest_the_bearing() -> None:
    # sectors 0-2 (45..18 deg) and 5-7 (0..-27 deg) traversable; the exploration bearing (14.04 deg)
    # lies in blocked sector 3: the near branch's span ends 3.96 deg away, the far one's 14.04 deg
    scores = np.array([0.75, 0.8, 0.72, 0.1, 0.1, 0.9, 0.99, 0.8, 0.1, 0.1])
    g = policy("genie-style").update(frame(sectors=scores))
    assert g.bearing_rad == pytest.approx(EXPLORATION_REL)
    # the safest of the near branch (sector 1, 31.5 deg): not the safest overall (sector 6,
    # -13.5 deg), nor G's closest traversable sector (2, 22.5 deg)
    assert math.degrees(g.heading_rad) == pytest.approx(CENTERS_DEG[1]) == pytest.approx(31.5)
    # the goal 7.1 deg right (fine column 7), in traversable sector 5 (0..-9 deg): kept as it is
    g = policy("genie-style").update(frame(goal_tiles=[(3, 7)], sectors=scores))
    assert g.mode == "goal" and g.heading_rad == pytest.approx(fine_rel(7))
    # the goal 2.4 deg left (fine column 5), in blocked sector 4 (9..0 deg): the far branch's span
    # starts 2.4 deg away, the near one's 15.6 deg: the safest of sectors 5-7, sector 6
    g = policy("genie-style").update(frame(goal_tiles=[(3, 5)], sectors=scores))
    assert math.degrees(g.heading_rad) == pytest.approx(-13.5)


def test_genie_style_breaks_safety_ties_toward_the_bearing() -> None:
    scores = np.array([0.8, 0.8, 0.8, 0.1, 0.1, 0.9, 0.1, 0.1, 0.1, 0.1])
    # the near branch is 0-2, all equally safe: sector 2 is nearest the 14 deg bearing
    g = policy("genie-style").update(frame(sectors=scores))
    assert math.degrees(g.heading_rad) == pytest.approx(22.5)


def test_genie_style_drives_a_feasible_bearing_itself() -> None:
    # the bearing's own sector 3 is traversable (its branch 0-5 is chosen) though sector 0 is safer:
    # reject-only, the bearing is driven unchanged
    scores = np.array([0.99, 0.8, 0.8, 0.75, 0.8, 0.8, 0.1, 0.1, 0.9, 0.9])
    g = policy("genie-style").update(frame(sectors=scores))
    assert g.heading_rad == pytest.approx(EXPLORATION_REL)


# -- EzReal-native: three whole-image angles, the mean of the last 5 keyframes ----------------------


def whole_image_frame(yaw: float, col: int, *, stamp_s: float = 0.0) -> PerceptionResult:
    """A result whose goal pyramid covers the whole image (the exploration call failed), the goal on
    fine column ``col`` of the image (53.3 px wide)."""
    coarse, mid, fine = np.full((2, 3), 0.05), np.full((4, 6), 0.05), np.full((8, 12), 0.05)
    fine[3, col], mid[1, col // 2], coarse[0, col // 4] = 0.9, 0.9, 0.9
    return PerceptionResult(
        obs=make_obs(0.0, 0.0, yaw, stamp_s=stamp_s),
        exploration_boxes=tile_boxes(image_box(CAMERA), 1, 4),
        exploration_scores=None,
        region=image_box(CAMERA),
        pyramid_scores=(coarse.ravel(), mid.ravel(), fine.ravel()),
        sector_scores=np.full(10, 0.9),
        failures=("exploration",),
    )


HFOV = math.pi / 2
COLUMN_DEG = {0: 30.0, 1: 0.0, 2: -30.0}  # EzReal's map_tile_to_cam_angles for a 90 deg camera


@pytest.mark.parametrize(
    "col, column",
    [(0, 0), (1, 0), (2, 1), (5, 1), (6, 1), (9, 1), (10, 2), (11, 2)],
)
def test_ezreal_native_maps_the_focus_pixel_to_a_whole_image_column(col: int, column: int) -> None:
    """In the shared region (u 160..480) fine column c is centred at u = 160 + 26.7 (c + 0.5); the
    image's thirds end at u = 213.3 and 426.7."""
    p = policy("ezreal-native")
    g = p.update(frame(yaw=0.2, goal_tiles=[(3, col)]))
    assert p.image_column(g.focus_px) == column
    assert g.mode == "goal" and math.degrees(g.bearing_rad - 0.2) == pytest.approx(COLUMN_DEG[column])


def test_ezreal_native_is_exact_on_a_whole_image_pyramid() -> None:
    for col, column in ((3, 0), (4, 1), (7, 1), (8, 2)):  # fine columns of 53.3 px over the image
        g = policy("ezreal-native").update(whole_image_frame(-0.4, col))
        assert g.mode == "goal" and math.degrees(g.bearing_rad + 0.4) == pytest.approx(COLUMN_DEG[column])


def test_ezreal_native_pinhole_angles_and_the_boundary_rule() -> None:
    p = EzRealNativePolicy(
        "ezreal-native",
        TaricConfig.for_platform("scout_mini"),
        ScriptedPerception(),
        np.random.default_rng(0),
        EzRealNativeConfig(column_angles="pinhole"),
    )
    p.reset(INSTRUCTION)
    p.perceive(make_obs(0.0, 0.0, 0.0))
    assert math.degrees(p.column_angle_rad(0)) == pytest.approx(math.degrees(math.atan2(320 - 320 / 3, 320)))
    assert p.column_angle_rad(1) == pytest.approx(0.0) and p.column_angle_rad(2) == pytest.approx(
        -p.column_angle_rad(0)
    )
    # pixels on a third's boundary go to the centre column
    assert p.image_column(np.array([640.0 / 3, 240.0])) == 1 and p.image_column(np.array([1280 / 3, 0])) == 1
    assert p.image_column(np.array([0.0, 0.0])) == 0 and p.image_column(np.array([640.0, 0.0])) == 2
    with pytest.raises(ValueError, match="column_angles"):
        EzRealNativeConfig(column_angles="linear")
    with pytest.raises(ValueError, match="n_keyframes"):
        EzRealNativeConfig(n_keyframes=0)


def test_ezreal_native_keeps_straight_ahead_before_any_keyframe_then_averages_the_last_five() -> None:
    p = policy("ezreal-native")
    g = p.update(frame(yaw=0.3))  # no keyframe: the camera's yaw, no exploration cue (14 deg)
    assert (
        g.mode == "exploration"
        and g.bearing_rad == pytest.approx(0.3)
        and g.heading_rad == pytest.approx(0.3)
    )
    shots = [(0.0, 1), (0.1, 5), (-0.1, 10), (0.2, 0), (0.0, 6), (0.1, 11)]  # (yaw, fine column)
    for i, (yaw, col) in enumerate(shots):
        g = p.update(frame(yaw=yaw, goal_tiles=[(3, col)], stamp_s=1.0 + i))
        assert g.mode == "goal"
    column = {1: 0, 5: 1, 10: 2, 0: 0, 6: 1, 11: 2}
    headings = [yaw + math.radians(COLUMN_DEG[column[col]]) for yaw, col in shots]
    assert p.keyframe_headings_rad == pytest.approx(headings[1:])
    kept = headings[1:]  # EzReal's average_angles: the unweighted circular mean
    mean = math.atan2(np.mean(np.sin(kept)), np.mean(np.cos(kept)))
    g = p.update(frame(yaw=0.1, stamp_s=10.0))
    assert g.mode == "memory" and g.bearing_rad == pytest.approx(mean)
    g = p.update(frame(30.0, -20.0, 0.1, stamp_s=11.0))  # a direction: blind to the robot's position
    assert g.bearing_rad == pytest.approx(mean)


def test_ezreal_native_uses_the_shared_visibility_gate() -> None:
    # a flat pyramid (no tile stands out) fails the shared gate: no keyframe, straight ahead
    p = policy("ezreal-native")
    flat = frame(yaw=0.5, goal_tiles=[(r, c) for r in range(8) for c in range(12)])
    g = p.update(flat)
    assert not g.visible and g.mode == "exploration" and g.bearing_rad == pytest.approx(0.5)
    assert p.keyframe_headings_rad == ()


# -- NoMaD-native: a fresh draw every update, no text goal ------------------------------------------


def test_nomad_native_draws_a_fresh_heading_every_update_among_traversable_sectors() -> None:
    scores = np.full(10, 0.1)
    scores[[1, 3, 4, 8]] = 0.9
    p = policy("nomad-native", seed=11)
    replica = np.random.default_rng(11)
    drawn = []
    for i in range(60):
        g = p.update(frame(sectors=scores, stamp_s=float(i)))
        expected = [1, 3, 4, 8][int(replica.integers(4))]  # one draw per update, no persistence
        assert g.mode == "exploration"
        assert math.degrees(g.heading_rad) == pytest.approx(CENTERS_DEG[expected])
        drawn.append(expected)
    assert set(drawn) == {1, 3, 4, 8}  # every traversable sector is drawn
    assert any(a != b for a, b in itertools.pairwise(drawn))  # the heading is not held
    assert p.rng.integers(1 << 30) == replica.integers(1 << 30)  # exactly one draw per update


def test_nomad_native_ignores_a_visible_goal() -> None:
    p = policy("nomad-native", seed=2)
    replica = np.random.default_rng(2)
    near = [(2, 5), (3, 5)]  # a goal nomad-style would home on
    g = p.update(frame(yaw=0.4, goal_tiles=near))
    assert g.visible and g.mode == "exploration"
    assert math.degrees(g.heading_rad - 0.4) == pytest.approx(CENTERS_DEG[int(replica.integers(10))])
    assert p.stats.modes == {"exploration": 1}


def test_nomad_native_with_nothing_traversable_looks_straight_ahead_without_a_draw() -> None:
    p = policy("nomad-native", seed=5)
    g = p.update(frame(yaw=0.7, sectors=np.full(10, 0.2)))
    assert g.bearing_rad == pytest.approx(0.7) and p.exploration_heading_rad == pytest.approx(0.7)
    assert g.heading_rad is None and g.turn_in_place  # the shared turn in place
    assert p.rng.integers(1 << 30) == np.random.default_rng(5).integers(1 << 30)  # no draw made


def test_nomad_native_guidance_depends_on_its_seed_only() -> None:
    def run(seed: int) -> list[float]:
        p = policy("nomad-native", seed=seed)
        return [p.update(frame(stamp_s=float(i))).heading_rad for i in range(20)]

    assert run(3) == run(3) and run(3) != run(4)


# -- self-stop: every method ----------------------------------------------------------------------


@pytest.mark.parametrize("name", [m for m in METHODS if m not in REFERENCES])
def test_each_method_stops_at_a_goal_it_sees_up_close_and_not_far_from_it(name) -> None:
    """A 3 m goal standing 2 m ahead (its foot in tile row 6, whose top edge bounds it at 2.67 m for
    a camera 1 m high) does not stop a method at once (> 2 m); read out 0.8 m closer (1.87 m:
    odometry carries the frame's point) it stops every method that reads the text goal, and 2.5 m
    back (5.2 m) none. At 20 m (foot in row 4: no bound) none stops. NoMaD-native cannot read a text goal
    and never stops."""
    for distance_m, expected in ((2.0, name != "nomad-native"), (20.0, False)):
        perception = ScriptedPerception(
            goal_in_world=np.array([distance_m, 0.0, 0.0]), goal_visible=True, goal_height_m=3.0
        )
        p = policy(name, perception=perception)
        assert not p.act(make_obs(0.0, 0.0, 0.0)).stop, (name, distance_m)
        assert p.guide(make_obs(0.8, 0.0, 0.0).world_from_base).stop is expected, (name, distance_m)
        assert not p.guide(make_obs(-2.5, 0.0, 0.0).world_from_base).stop
