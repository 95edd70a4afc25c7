import math
from dataclasses import replace

import numpy as np
import pytest

from conftest import CAMERA, ScriptedPerception, make_obs
from taric.config import CueConfig, TaricConfig
from taric.cues import box_centers, tile_boxes
from taric.geometry import PinholeCamera, camera_yaw, wrap_angle
from taric.navigator import TaricNavigator
from taric.traversability import sector_centers_rad

CENTERS = sector_centers_rad(CAMERA.hfov_rad, 10)


def navigator_for(
    perception: ScriptedPerception, config: TaricConfig | None = None, seed: int = 0
) -> TaricNavigator:
    navigator = TaricNavigator(config or TaricConfig(), perception, CAMERA, np.random.default_rng(seed))
    navigator.reset("Deliver the package to the red library entrance. Follow the path along the lawn.")
    return navigator


def true_yaw(goal: np.ndarray, x: float, y: float) -> float:
    return math.atan2(goal[1] - y, goal[0] - x)


def drive_visible(navigator: TaricNavigator, perception: ScriptedPerception, n: int = 12):
    """Drive north-east past the goal with it in view until the memory exists."""
    perception.goal_visible = True
    guidance = None
    for i in range(n):
        x, y = 2.0 * i, -1.5 * i
        guidance = navigator.step(make_obs(x, y, true_yaw(perception.goal_in_world, x, y), stamp_s=i))
    return guidance, (x, y)


def test_mode_sequence_exploration_goal_memory_exploration() -> None:
    perception = ScriptedPerception()
    navigator = navigator_for(perception)

    # 1. no evidence: the exploration bearing, the centre ray of the top strip (index 1)
    guidance = navigator.step(make_obs(0.0, 0.0, 0.0))
    assert (guidance.mode, guidance.visible) == ("exploration", False)
    strip_center = box_centers(tile_boxes([0, 0, 640, 480], 1, 4)[1])[0]
    assert guidance.bearing_rad == pytest.approx(CAMERA.relative_angle_of_pixel_column(strip_center[0]))
    assert guidance.heading_rad == pytest.approx(guidance.bearing_rad)  # all sectors traversable
    assert guidance.memory_mean is None and guidance.focus_px is None

    # 2. the goal shows: goal mode, the bearing points at the goal, the memory bootstraps
    guidance, (x, y) = drive_visible(navigator, perception)
    assert (guidance.mode, guidance.visible) == ("goal", True)
    assert guidance.focus_px is not None
    assert abs(wrap_angle(guidance.bearing_rad - true_yaw(perception.goal_in_world, x, y))) < math.radians(
        3.0
    )
    assert navigator.memory.initialized
    assert (
        np.linalg.norm(guidance.memory_mean[:2] - perception.goal_in_world[:2]) < 3.0
    )  # tiles quantise height

    # 3. the cue is lost: memory mode, the bearing from the memory at the current pose, a cone
    perception.goal_visible = False
    x, y = x + 3.0, y - 3.0
    yaw_to_goal = true_yaw(perception.goal_in_world, x, y)
    guidance = navigator.step(make_obs(x, y, yaw_to_goal + 0.1))
    assert (guidance.mode, guidance.visible) == ("memory", False)
    assert abs(wrap_angle(guidance.bearing_rad - yaw_to_goal)) < math.radians(5.0)
    assert math.radians(15.0) <= guidance.cone_half_angle_rad <= math.radians(60.0)
    assert guidance.heading_rad == pytest.approx(guidance.bearing_rad)

    # 4. nothing traversable inside the cone: fall back to the exploration-driven heading
    # (bearing 34 deg right of the camera, only the leftmost sector at 40.5 deg left is free: 75 deg
    # apart, wider than the widest cone)
    perception.sector_scores = np.array([0.9] + [0.1] * 9)
    cam_yaw = yaw_to_goal + 0.6
    for _ in range(navigator.config.traversability.std_window):
        guidance = navigator.step(make_obs(x, y, cam_yaw))
    assert guidance.mode == "exploration"
    assert guidance.heading_rad == pytest.approx(float(wrap_angle(cam_yaw + CENTERS[0])))
    assert navigator.stats.modes["memory"] >= 1 and navigator.stats.modes["exploration"] >= 2


def test_goal_bearing_is_grounded_to_closest_traversable_sector() -> None:
    perception = ScriptedPerception(goal_in_world=np.array([30.0, 0.0, 1.0]), goal_visible=True)
    perception.sector_scores = np.array([0.1] * 6 + [0.9] * 4)  # the goal, dead ahead, is blocked
    navigator = navigator_for(perception)
    guidance = navigator.step(make_obs(0.0, 0.0, 0.0))
    assert guidance.mode == "goal"
    assert abs(guidance.bearing_rad) < math.radians(5.0)
    assert guidance.heading_rad == pytest.approx(CENTERS[6])  # -13.5 deg, the closest free sector
    no_grounding = navigator_for(perception, TaricConfig().ablation("no_grounding"))
    guidance = no_grounding.step(make_obs(0.0, 0.0, 0.0))
    assert guidance.heading_rad == pytest.approx(guidance.bearing_rad)


def test_memory_bearing_outside_view_turns_in_place() -> None:
    perception = ScriptedPerception()
    navigator = navigator_for(perception)
    _, (x, y) = drive_visible(navigator, perception)
    perception.goal_visible = False
    yaw_away = true_yaw(perception.goal_in_world, x, y) + math.pi  # goal behind
    navigator.step(make_obs(x, y, yaw_away))  # a hand-set frame this far off is skipped once (stale)
    guidance = navigator.step(make_obs(x, y, yaw_away))
    assert guidance.mode == "memory"
    assert guidance.turn_in_place
    assert guidance.turn_target_rad == pytest.approx(guidance.bearing_rad)
    assert guidance.heading_rad == pytest.approx(guidance.bearing_rad)


def test_nothing_traversable_searches_on_a_latched_side() -> None:
    perception = ScriptedPerception(sector_scores=np.full(10, 0.1))
    navigator = navigator_for(perception)
    guidance = navigator.step(make_obs(0.0, 0.0, 0.0))
    assert guidance.heading_rad is None and guidance.turn_in_place
    assert guidance.turn_target_rad == pytest.approx(CAMERA.hfov_rad)  # exploration bearing is left
    # Having turned left, the bearing now lies to the right; the search keeps turning left.
    perception.exploration_scores = np.array([0.1, 0.2, 0.3, 0.9])
    guidance = navigator.step(make_obs(0.0, 0.0, 1.0))
    assert guidance.turn_target_rad == pytest.approx(1.0 + CAMERA.hfov_rad)


def test_guide_reads_the_memory_at_the_current_pose() -> None:
    perception = ScriptedPerception()
    navigator = navigator_for(perception)
    _, (x, y) = drive_visible(navigator, perception)
    perception.goal_visible = False
    yaw = true_yaw(perception.goal_in_world, x, y)
    capture = make_obs(x, y, yaw)
    first = navigator.step(capture)
    moved = make_obs(x + 10.0, y + 8.0, yaw)
    later = navigator.guide(moved.world_from_base)
    expected = true_yaw(navigator.memory.mean, x + 10.0, y + 8.0)
    assert later.bearing_rad == pytest.approx(expected)
    assert abs(wrap_angle(later.bearing_rad - first.bearing_rad)) > math.radians(5.0)
    assert later.stamp_s == first.stamp_s  # same perception result


def test_failing_model_degrades_and_is_counted() -> None:
    perception = ScriptedPerception(fail={"exploration", "goal", "sectors", "parse"})
    navigator = TaricNavigator(TaricConfig(), perception, CAMERA, np.random.default_rng(0))
    phrases = navigator.reset("Go to the red library entrance.")
    assert phrases.goal == "Go to the red library entrance."
    for i in range(3):
        guidance = navigator.step(make_obs(0.0, 0.0, 0.3, stamp_s=i))
        assert not guidance.perception_ok and not guidance.visible
        assert guidance.mode == "exploration"
        assert guidance.bearing_rad == pytest.approx(0.3)  # no exploration cue: straight ahead
    assert navigator.stats.failures == {"parse": 1, "exploration": 3, "goal": 3, "sectors": 3}
    assert navigator.stats.perception_failures == 10


def test_malformed_replies_degrade_and_are_counted() -> None:
    perception = ScriptedPerception(malformed={"goal", "sectors"}, goal_visible=True)
    navigator = navigator_for(perception)
    guidance = navigator.step(make_obs(0.0, 0.0, 0.0))
    assert not guidance.visible and not guidance.perception_ok
    assert navigator.stats.failures == {"goal": 1, "sectors": 1}
    assert navigator.profile.n_updates == 0


def test_profile_restarts_when_the_camera_turns_past_a_sector() -> None:
    perception = ScriptedPerception()
    navigator = navigator_for(perception)
    navigator.step(make_obs(0.0, 0.0, 0.0))
    navigator.step(make_obs(0.0, 0.0, math.radians(5.0)))
    assert navigator.profile.n_updates == 2
    navigator.step(make_obs(0.0, 0.0, math.radians(20.0)))
    assert navigator.profile.n_updates == 1
    # small turns add up: measured from where the history began, not step to step
    for step, yaw_deg in enumerate((25.0, 28.0), start=2):
        navigator.step(make_obs(0.0, 0.0, math.radians(yaw_deg)))
        assert navigator.profile.n_updates == step
    navigator.step(make_obs(0.0, 0.0, math.radians(31.0)))
    assert navigator.profile.n_updates == 1


def test_failed_sector_scores_never_ground_in_a_turned_frame() -> None:
    perception = ScriptedPerception(sector_scores=np.array([0.9] * 3 + [0.1] * 7))
    fresh_views = replace(TaricConfig(), cues=replace(CueConfig(), stale_view_rad=None))
    navigator = navigator_for(perception, fresh_views)  # the frame's own exploration bearing
    guidance = navigator.step(make_obs(0.0, 0.0, 0.0))
    assert guidance.heading_rad == pytest.approx(CENTERS[2])
    perception.fail = {"sectors"}
    guidance = navigator.step(make_obs(0.0, 0.0, math.radians(90.0)))
    assert not guidance.traversable.any()  # the old mask described directions 90 deg away
    assert guidance.heading_rad is None and guidance.turn_in_place
    same_view = navigator_for(ScriptedPerception(sector_scores=np.array([0.9] * 3 + [0.1] * 7)))
    same_view.step(make_obs(0.0, 0.0, 0.0))
    same_view.perception.fail = {"sectors"}
    guidance = same_view.step(make_obs(0.0, 0.0, math.radians(2.0)))
    assert guidance.traversable[:3].all()  # a small turn keeps the recent evidence


def test_vertical_camera_is_rejected_at_the_boundary() -> None:
    navigator = navigator_for(ScriptedPerception())
    obs = make_obs(0.0, 0.0, 0.0)
    down = obs.world_from_cam.copy()
    down[:3, :3] = np.diag([1.0, -1.0, -1.0])  # optical z points down
    looking_down = type(obs)(
        rgb=obs.rgb, stamp_s=0.0, camera=obs.camera, world_from_cam=down, world_from_base=obs.world_from_base
    )
    with pytest.raises(ValueError, match="vertical"):
        navigator.step(looking_down)


def test_tilted_camera_bearings_use_the_ground_plane() -> None:
    perception = ScriptedPerception(goal_in_world=np.array([30.0, 10.0, 0.0]), goal_visible=True)
    navigator = navigator_for(perception)
    obs = make_obs(0.0, 0.0, 0.0)
    pitch = np.eye(4)
    c, s = math.cos(0.3), math.sin(0.3)
    pitch[:3, :3] = [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]  # pitched down about optical x
    tilted = type(obs)(
        rgb=obs.rgb,
        stamp_s=0.0,
        camera=obs.camera,
        world_from_cam=obs.world_from_cam @ pitch,
        world_from_base=obs.world_from_base,
    )
    guidance = navigator.step(tilted)
    assert guidance.visible
    assert abs(wrap_angle(guidance.bearing_rad - math.atan2(10.0, 30.0))) < math.radians(4.0)


def test_no_cue_extraction_uses_whole_image_and_goal_guess() -> None:
    perception = ScriptedPerception()
    navigator = navigator_for(perception, TaricConfig().ablation("no_cue_extraction"))
    result = navigator.perceive(make_obs(0.0, 0.0, 0.0))
    assert "exploration" not in perception.calls
    np.testing.assert_allclose(result.region, [0, 0, 640, 480])
    guidance = navigator.update(result)
    assert guidance.mode == "exploration" and not guidance.visible
    # flat goal map: the guess is the top-left fine tile of the top-left coarse tile, not straight ahead
    assert guidance.bearing_rad == pytest.approx(CAMERA.relative_angle_of_pixel_column(640.0 / 24))


def test_2d_memory_is_stale_under_translation() -> None:
    readings = {}
    for kind in ("full", "2d_memory"):
        perception = ScriptedPerception()
        navigator = navigator_for(perception, TaricConfig().ablation(kind))
        _, (x, y) = drive_visible(navigator, perception)
        perception.goal_visible = False
        last_seen = true_yaw(perception.goal_in_world, x, y)
        guidance = navigator.step(make_obs(x + 15.0, y + 25.0, last_seen))
        readings[kind] = (guidance, last_seen, true_yaw(perception.goal_in_world, x + 15.0, y + 25.0))
    guidance_2d, last_seen, truth = readings["2d_memory"]
    assert guidance_2d.mode == "memory" and guidance_2d.memory_mean is None
    assert guidance_2d.cone_half_angle_rad == pytest.approx(math.radians(15.0))
    assert abs(wrap_angle(guidance_2d.bearing_rad - last_seen)) < math.radians(3.0)  # stale
    guidance_3d, _, _ = readings["full"]
    assert abs(wrap_angle(guidance_3d.bearing_rad - truth)) < abs(wrap_angle(guidance_2d.bearing_rad - truth))


def test_same_seed_same_guidance() -> None:
    def run(seed: int) -> list[float]:
        perception = ScriptedPerception()
        navigator = navigator_for(perception, seed=seed)
        drive_visible(navigator, perception)
        return list(navigator.memory.mean)

    assert run(7) == run(7)


def test_bad_use_raises() -> None:
    perception = ScriptedPerception()
    navigator = TaricNavigator(TaricConfig(), perception, CAMERA, np.random.default_rng(0))
    with pytest.raises(RuntimeError, match="reset"):
        navigator.step(make_obs(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="instruction"):
        navigator.reset("   ")
    navigator.reset("Go to the red library entrance.")
    with pytest.raises(RuntimeError, match="update"):
        navigator.guide(make_obs(0.0, 0.0, 0.0).world_from_base)
    other = PinholeCamera.from_hfov(320, 240, math.radians(90.0))
    with pytest.raises(ValueError, match="camera"):
        navigator.step(make_obs(0.0, 0.0, 0.0, camera=other))
    with pytest.raises(TypeError, match="rng"):
        TaricNavigator(TaricConfig(), perception, CAMERA, rng=0)  # type: ignore[arg-type]
    navigator.step(make_obs(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="world_from_base"):
        navigator.guide(np.full((4, 4), np.nan))


def test_camera_yaw_of_fixture_is_level() -> None:
    assert camera_yaw(make_obs(0.0, 0.0, 0.7).world_from_cam) == pytest.approx(0.7)


def test_a_stale_view_keeps_the_previous_exploration_bearing() -> None:
    """Captured facing more than 45 deg from the last commanded heading, with no goal in view:
    the frame does not replace the guidance state, the robot keeps executing its command."""
    perception = ScriptedPerception()
    navigator = navigator_for(perception)
    first = navigator.step(make_obs(0.0, 0.0, 0.0))
    assert first.mode == "exploration" and first.heading_rad is not None
    command = first.heading_rad
    # the next frame was taken facing back along the path (a view captured before a turn)
    back = navigator.step(make_obs(0.0, 0.0, math.pi))
    assert navigator.stats.stale_views == 1 and navigator.stats.steps == 2
    assert back.bearing_rad == pytest.approx(first.bearing_rad)  # the previous exploration bearing
    assert back.heading_rad == pytest.approx(command) and not back.turn_in_place
    assert navigator.profile.n_updates == 1  # its sectors describe a direction the robot left
    # never two in a row: a robot that does not follow its command still gets every other frame
    again = navigator.step(make_obs(0.0, 0.0, math.pi))
    assert navigator.stats.stale_views == 1 and navigator.profile.n_updates == 1  # restarted, used
    assert again.bearing_rad != pytest.approx(first.bearing_rad)
    # a frame far from the command that shows the goal is used: goal evidence is world-anchored
    only_right = np.array([0.1] * 9 + [0.9])  # the goal bearing snaps to the rightmost sector
    left = np.array([0.9, 0.8, 0.1, 0.1])  # the goal (26.6 deg left) lies in the top-K region
    seen = navigator_for(
        ScriptedPerception(goal_visible=True, sector_scores=only_right, exploration_scores=left)
    )
    snapped = seen.step(make_obs(0.0, 0.0, 0.0))
    assert snapped.visible and snapped.heading_rad == pytest.approx(CENTERS[-1])
    seen.perception.exploration_scores = np.array([0.1, 0.9, 0.9, 0.1])  # now straight ahead
    facing_goal = seen.step(make_obs(0.0, 0.0, math.atan2(20.0, 40.0)))  # 67 deg from the command
    assert facing_goal.visible and seen.stats.stale_views == 0 and seen.stats.visible_steps == 2
    # a frame facing within 45 deg of the command is fresh: its own exploration bearing is used
    fresh = navigator_for(ScriptedPerception())
    fresh.step(make_obs(0.0, 0.0, 0.0))
    turned = fresh.step(make_obs(0.0, 0.0, command + math.radians(30.0)))
    assert fresh.stats.stale_views == 0 and turned.bearing_rad != pytest.approx(first.bearing_rad)
    # disabled: every frame's own bearing (the paper's literal text)
    literal = replace(TaricConfig(), cues=replace(CueConfig(), stale_view_rad=None))
    plain = navigator_for(ScriptedPerception(), literal)
    plain.step(make_obs(0.0, 0.0, 0.0))
    plain.step(make_obs(0.0, 0.0, math.pi))
    assert plain.stats.stale_views == 0
    with pytest.raises(ValueError, match="stale_view_rad"):
        CueConfig(stale_view_rad=0.0)


@pytest.mark.parametrize(("ablation", "released"), [("full", True), ("paper_bootstrap", False)])
def test_an_empty_belief_looked_at_up_close_is_released(ablation: str, released: bool) -> None:
    """Negative evidence (MemoryConfig.release_radius_m): twice in view within 8 m and not seen,
    the belief is dropped and guidance returns to exploration; the paper preset keeps it."""
    perception = ScriptedPerception()
    navigator = navigator_for(perception, TaricConfig().ablation(ablation))
    drive_visible(navigator, perception)
    assert navigator.memory.initialized
    perception.goal_visible = False  # e.g. the belief was a distractor's, now plainly not the goal
    mean = navigator.memory.mean
    x, y = float(mean[0]) - 4.0, float(mean[1]) - 3.0  # 5 m away, facing the mean
    modes = [navigator.step(make_obs(x, y, true_yaw(mean, x, y), stamp_s=20 + i)).mode for i in range(3)]
    if released:
        assert modes == ["memory", "exploration", "exploration"]
        assert navigator.stats.memory_releases == 1 and not navigator.memory.initialized
    else:
        assert modes == ["memory"] * 3
        assert navigator.stats.memory_releases == 0 and navigator.memory.initialized


def test_a_blocked_memory_cone_is_not_turned_back_to_from_its_fallback() -> None:
    """The memory's cone is blocked in view, so guidance falls back to the exploration heading and
    the robot turns there: the memory bearing, now out of view, must not pull it straight back
    (that loop turned the robot on the spot every 2.8 s for the rest of an episode)."""
    perception = ScriptedPerception()
    config = TaricConfig()
    narrow = replace(config, memory=replace(config.memory, theta_max_rad=math.radians(20.0)))
    navigator = navigator_for(perception, narrow)
    _, (x, y) = drive_visible(navigator, perception)
    perception.goal_visible = False
    x, y = x - 20.0, y - 20.0
    to_memory = true_yaw(navigator.memory.mean, x, y)
    perception.sector_scores = np.array([0.9] + [0.1] * 9)  # only the leftmost sector (40.5 deg) is free
    for _ in range(navigator.config.traversability.std_window):
        blocked = navigator.step(make_obs(x, y, to_memory))
    assert blocked.mode == "exploration" and not blocked.turn_in_place
    assert blocked.heading_rad == pytest.approx(float(wrap_angle(to_memory + CENTERS[0])))
    # the robot has turned towards that heading and beyond: the memory bearing is out of view
    perception.sector_scores = np.full(10, 0.9)
    turned = navigator.step(make_obs(x, y, to_memory + math.radians(55.0)))
    assert not turned.turn_in_place
    assert turned.heading_rad is not None
    assert abs(wrap_angle(turned.heading_rad - (to_memory + math.radians(55.0)))) < CAMERA.hfov_rad / 2.0
    # facing far from the belief, beyond the field of view plus the cone: the detour follows the
    # edge of the view nearest to the memory bearing (unrestricted G) rather than exploring away
    away = to_memory + math.radians(120.0)
    for i in range(3):
        far = navigator.step(make_obs(x, y, away, stamp_s=40.0 + i))
    assert far.mode == "memory" and not far.turn_in_place
    assert far.heading_rad == pytest.approx(float(wrap_angle(away + CENTERS[-1])))  # rightmost sector


def test_stale_view_filter_skips_turned_frames_never_twice_in_a_row() -> None:
    from taric.navigator import StaleViewFilter

    views = StaleViewFilter(math.radians(45.0))
    turned = make_obs(0.0, 0.0, math.radians(90.0)).world_from_cam
    assert not views.skip(turned, visible=False, has_state=True)  # no command yet
    views.commanded(0.0, False, None)  # drive east
    assert not views.skip(turned, visible=False, has_state=False)  # nothing to keep yet
    assert not views.skip(turned, visible=True, has_state=True)  # a visible goal is never stale
    assert views.skip(turned, visible=False, has_state=True)
    assert not views.skip(turned, visible=False, has_state=True)  # never two in a row
    assert views.skip(turned, visible=False, has_state=True)
    views.commanded(None, True, math.radians(80.0))  # a turn: its target is the command
    assert not views.skip(turned, visible=False, has_state=True)
    views.reset()
    assert views.command_yaw_rad is None
    assert not StaleViewFilter(None).skip(turned, visible=False, has_state=True)


def test_taric_stops_at_a_goal_it_sees_up_close_and_not_far_from_it() -> None:
    """Self-stop (``StopConfig``): a 3 m goal whose foot is on the ground 2 m ahead shows down to
    tile row 6, whose top edge's ray meets the ground 1 * 320 / 120 = 2.67 m ahead (the bound):
    not yet within 2 m; read out 0.8 m further on (odometry carries the point), 1.87 m: stop. At
    20 m the foot is in row 4, whose top edge is the horizon (no bound): no stop, though the goal is
    as visible; nor for a goal that does not stand above the horizon (a flat thing on the ground)."""
    closer = make_obs(0.8, 0.0, 0.0).world_from_base
    for distance_m, height_m, expected in ((2.0, 3.0, True), (20.0, 3.0, False), (2.0, 0.0, False)):
        perception = ScriptedPerception(
            goal_in_world=np.array([distance_m, 0.0, 0.0]), goal_visible=True, goal_height_m=height_m
        )
        navigator = navigator_for(perception)
        guidance = navigator.step(make_obs(0.0, 0.0, 0.0))
        assert guidance.visible and not guidance.stop, (distance_m, height_m)
        assert navigator.guide(closer).stop is expected, (distance_m, height_m)
    perception = ScriptedPerception(
        goal_in_world=np.array([2.0, 0.0, 0.0]), goal_visible=True, goal_height_m=3.0
    )
    off = replace(TaricConfig(), stop=replace(TaricConfig().stop, enabled=False))
    navigator = navigator_for(perception, off)
    navigator.step(make_obs(0.0, 0.0, 0.0))
    assert not navigator.guide(closer).stop


def test_taric_reads_the_stop_range_from_a_memory_that_agrees_with_the_frame() -> None:
    """With ``memory_gate_m`` the range comes from the memory's belief when it lies within the gate
    of the frame's apparent goal point, else from the point; a belief alone never stops the robot.
    By default the point alone counts."""
    from taric.geometry import pose_from_xy_yaw

    here = pose_from_xy_yaw(0.0, 0.0, 0.0)
    point = np.array([2.0, 0.0])
    default = navigator_for(ScriptedPerception())
    assert default.arrived(point, np.array([4.0, 0.0, 1.0]), here)  # the point: 2.0 m <= 2.0 m
    gated = replace(TaricConfig(), stop=replace(TaricConfig().stop, memory_gate_m=5.0))
    navigator = navigator_for(ScriptedPerception(), gated)
    assert navigator.arrived(point, None, here)  # no belief: the point
    assert not navigator.arrived(point, np.array([4.0, 0.0, 1.0]), here)  # belief 4 m away, agrees
    assert navigator.arrived(point, np.array([40.0, 0.0, 1.0]), here)  # belief disagrees: the point
    assert not navigator.arrived(None, np.array([1.0, 0.0, 1.0]), here)  # no frame shows the foot
    assert not navigator.arrived(np.array([3.0, 0.0]), None, here)
