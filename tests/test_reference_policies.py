"""The reference policies (``taric.policies.reference``): the ground-truth route field on a small
world with a wall and a gap, pure pursuit by known answers, the oracle's timing and pose, TARIC
with oracle exploration, and the registry's rule that only references get the ground truth."""

import itertools
import math
import re

import numpy as np
import pytest

from conftest import ScriptedPerception, make_obs
from taric.geometry import forward_camera_pose, pose_from_xy_yaw
from taric.policies import METHODS, REFERENCES, make_policy
from taric.policies.reference import (
    OracleRoutePolicy,
    RouteOracle,
    RouteResult,
    TaricOracleExplorationPolicy,
    pursuit_point,
)
from taric.policies.taric import TaricPolicy
from taric.sim.episode import Episode, EpisodeConfig, run_episode
from taric.sim.perception import SimPerception
from taric.sim.visibility import goal_visible
from taric.sim.world import NO_OBJECT, Terrain, World, WorldObject
from taric.types import Observation

INSTRUCTION = "Go to the red library entrance. Pass the grey wall."
START = (20.0, 10.0)
GOAL = (101.0, 10.0)
WALL_X, GAP_Y = (60.0, 62.0), 45.0


def wall_world() -> World:
    """120 m x 60 m of pavement; a wall 2 m thick at x in [60, 62) from y = 0 to 45 (a 15 m gap
    north of it); the goal, a red door, on a 2 m pillar at (101, 10)."""
    shape = (120, 240)
    terrain = np.full(shape, Terrain.PAVED, dtype=np.uint8)
    top = np.zeros(shape, np.float32)
    object_id = np.full(shape, NO_OBJECT, np.int32)
    terrain[:90, 120:124], top[:90, 120:124], object_id[:90, 120:124] = Terrain.BUILDING, 4.0, 1
    terrain[18:22, 200:204], top[18:22, 200:204], object_id[18:22, 200:204] = Terrain.BUILDING, 3.0, 0
    door = WorldObject(
        "red library entrance", "poi", (*GOAL, 1.5), (220, 30, 30), ("red", "library", "entrance")
    )
    wall = WorldObject("grey wall", "building", (61.0, 22.0, 2.0), (120, 120, 120), ("grey", "wall"))
    return World(
        name="wall",
        seed=0,
        cell_m=0.5,
        origin_m=(0.0, 0.0),
        terrain=terrain,
        ground_m=np.zeros(shape, np.float32),
        top_m=top,
        object_id=object_id,
        objects=[door, wall],
    )


@pytest.fixture(scope="module")
def world() -> World:
    return wall_world()


@pytest.fixture(scope="module")
def oracle(world) -> RouteOracle:
    oracle = RouteOracle(world, 0, "scout_mini")
    oracle.field_for(START, 1.0)
    return oracle


EPISODE = Episode(
    scene="wall",
    scene_seed=0,
    index=0,
    platform="scout_mini",
    start_xy_yaw=(*START, 0.0),
    goal_index=0,
    instruction=INSTRUCTION,
    goal_phrase="red library entrance",
    exploration_phrase="past the grey wall",
    shortest_path_m=110.0,
)
SHORT = EpisodeConfig(image_width_px=160, image_height_px=120, time_budget_s=300.0)


def truth_obs(x, y, yaw, *, odom=None, stamp_s=0.0) -> Observation:
    """An observation whose true pose (``extras["world_from_cam_gt"]``) is (x, y, yaw) and whose
    odometry pose is ``odom`` (default: the true pose)."""
    obs = make_obs(*(odom or (x, y, yaw)), stamp_s=stamp_s)
    true_cam = forward_camera_pose(pose_from_xy_yaw(x, y, yaw), 1.0)
    return Observation(
        rgb=obs.rgb,
        stamp_s=stamp_s,
        camera=obs.camera,
        world_from_cam=obs.world_from_cam,
        world_from_base=obs.world_from_base,
        extras={"world_from_cam_gt": true_cam},
    )


def reference(name, world, perception=None):
    p = make_policy(
        name,
        perception or ScriptedPerception(),
        platform="scout_mini",
        rng=np.random.default_rng(0),
        world=world,
        goal_index=0,
    )
    p.reset(INSTRUCTION)
    return p


# -- the route field ------------------------------------------------------------------------------


def test_traced_route_goes_through_the_gap_and_ends_at_the_goal(world, oracle) -> None:
    field = oracle.field
    points, reaches = field.trace(START, max_length_m=1e6)
    assert reaches
    np.testing.assert_array_equal(points[0], START)
    crossing = points[(points[:, 0] >= WALL_X[0] - 1.0) & (points[:, 0] <= WALL_X[1] + 1.0)]
    assert len(crossing) and crossing[:, 1].min() > GAP_Y  # around the wall's end, not through it
    end = points[-1]
    assert math.dist(end, GOAL) <= 2.5  # inside the 3 m stop radius with a margin
    camera = forward_camera_pose(pose_from_xy_yaw(*end, 0.0), 1.0)
    assert goal_visible(world, 0, camera, require_view=False)  # the runner's success test holds there
    for a, b in itertools.pairwise(points[1:]):  # neighbour steps on enterable cells
        assert field.clear(a, b, skip_m=0.0)
    length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
    assert 100.0 < length < 125.0  # (20, 10) -> (61, 46) -> (99, 11): ~108 m taut


def test_following_the_field_downhill_strictly_decreases_the_cost(oracle) -> None:
    field = oracle.field
    for start in (START, (40.0, 55.0), (80.0, 40.0), (110.0, 50.0)):
        cells, reaches = field.cells_from(*field.snap(start), 1e6)
        costs = np.array([field.cost_to_goal[c] for c in cells])
        assert reaches and np.all(np.diff(costs) < 0.0)
        assert costs[-1] == 0.0 and any(np.array_equal(cells[-1], e) for e in field.ends)


def test_a_trace_is_bounded_by_its_look_ahead(oracle) -> None:
    points, reaches = oracle.field.trace(START, max_length_m=30.0)
    assert not reaches
    steps = np.linalg.norm(np.diff(points[1:], axis=0), axis=1)
    assert 30.0 <= steps.sum() < 30.0 + 1.5


def test_a_start_the_field_does_not_reach_has_no_route() -> None:
    blocked = wall_world()
    blocked.terrain[:, 150:160] = Terrain.WATER  # a river between the start and the goal
    oracle = RouteOracle(blocked, 0, "scout_mini")
    assert oracle.capture(truth_obs(*START, 0.0)) is None
    p = make_policy(
        "oracle-route", ScriptedPerception(), platform="scout_mini", rng=np.random.default_rng(0),
        world=blocked, goal_index=0,
    )  # fmt: skip
    p.reset(INSTRUCTION)
    g = p.update(p.perceive(truth_obs(*START, 0.0)))
    assert g.heading_rad is None and not g.turn_in_place  # it stops: it never drives blind
    assert p.off_field_captures == 1


# -- pure pursuit ---------------------------------------------------------------------------------


def test_pure_pursuit_known_answers() -> None:
    route = np.array([[0.0, 0.0], [20.0, 0.0]])
    target, along, total = pursuit_point(route, (0.0, 0.0), 5.0)
    np.testing.assert_allclose(target, (5.0, 0.0))
    assert (along, total) == (0.0, 20.0)
    target, along, _ = pursuit_point(route, (3.0, 1.0), 5.0)  # beside the route: project, then ahead
    np.testing.assert_allclose(target, (8.0, 0.0))
    assert along == pytest.approx(3.0)
    target, _, _ = pursuit_point(route, (18.0, 0.0), 5.0)  # near the end: the end
    np.testing.assert_allclose(target, (20.0, 0.0))
    # a segment the test refuses: the farthest accepted point nearer, not nearer than 1 m
    target, _, _ = pursuit_point(route, (0.0, 0.0), 5.0, clear=lambda a, b: b[0] <= 3.2)
    np.testing.assert_allclose(target, (3.0, 0.0))
    target, _, _ = pursuit_point(route, (0.0, 0.0), 5.0, clear=lambda a, b: False)
    np.testing.assert_allclose(target, (1.0, 0.0))
    # the window keeps a route that bends back near itself from being short-cut
    hairpin = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 2.0], [0.0, 2.0]])
    target, along, _ = pursuit_point(hairpin, (2.0, 1.2), 5.0, window_m=10.0)
    assert along == pytest.approx(2.0) and target[1] == 0.0


def test_oracle_steers_along_its_route(world) -> None:
    p = reference("oracle-route", world)
    result = p.perceive(truth_obs(30.0, 50.0, 0.0))  # north of the wall, the route runs east
    guidance = p.update(result)
    assert guidance.mode == "oracle" and not guidance.turn_in_place and not guidance.visible
    route = result.route.route_xy
    on_route = route[3]
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))])
    ahead = [np.interp(along[3] + 5.0, along, route[:, i]) for i in (0, 1)]  # 5 m further on
    east = math.atan2(ahead[1] - on_route[1], ahead[0] - on_route[0])
    assert abs(east) < 0.5

    def error(yaw):
        g = p.guide(pose_from_xy_yaw(*on_route, yaw))
        return math.remainder(g.heading_rad - yaw, 2.0 * math.pi)

    assert error(east) == pytest.approx(0.0, abs=0.05)  # on the route facing along it
    assert error(east + 2.0) < -1.5  # facing left of it: turns right (clockwise)
    assert error(east - 2.0) > 1.5  # facing right of it: turns left
    assert guidance.bearing_rad == guidance.heading_rad


def test_pursuit_does_not_cut_the_corner_round_the_wall(oracle) -> None:
    field = oracle.field
    points, _ = field.trace(START, max_length_m=1e6)
    cut = 0
    for xy in points[1:-5]:
        target, _, _ = oracle.target(oracle.capture(truth_obs(*xy, 0.0)), xy)
        assert field.clear(xy, target)
        unchecked, _, _ = pursuit_point(points, xy, oracle.lookahead_m)
        cut += not field.clear(xy, unchecked)
    assert cut > 0  # pure pursuit alone would have driven into the wall somewhere


# -- the oracle-route policy ---------------------------------------------------------------------


def test_oracle_asks_the_model_nothing_and_applies_its_route_after_the_latency(world) -> None:
    perception = ScriptedPerception(fail={"parse"})
    p = reference("oracle-route", world, perception)
    assert isinstance(p, OracleRoutePolicy) and p.stats.perception_failures == 0
    with pytest.raises(RuntimeError, match="update"):
        p.guide(pose_from_xy_yaw(*START, 0.0))
    at_capture = p.perceive(truth_obs(*START, 0.0, stamp_s=1.0))
    assert isinstance(at_capture, RouteResult) and at_capture.failures == ()
    np.testing.assert_array_equal(at_capture.route.route_xy[0], START)  # traced at the capture pose
    assert perception.calls == []
    # applied later, read out at the current pose: the capture's route, not one traced from here
    g = p.update(at_capture)
    assert g.stamp_s == 1.0 and p.stats.steps == 1 and p.stats.modes == {"oracle": 1}
    later = p.perceive(truth_obs(40.0, 20.0, 0.0, stamp_s=3.8))
    now = pose_from_xy_yaw(25.0, 14.0, 0.0)
    target, _, _ = p.oracle.target(at_capture.route, now[:2, 3])
    assert p.guide(now).heading_rad == pytest.approx(math.atan2(target[1] - 14.0, target[0] - 25.0))
    assert p.update(later).stamp_s == 3.8
    p.reset(INSTRUCTION)
    assert p.stats.steps == 0 and perception.calls == []


def test_oracle_traces_from_the_true_pose_and_steers_in_the_odometry_frame(world) -> None:
    truth = reference("oracle-route", world)
    drifted = reference("oracle-route", world)
    g_truth = truth.update(truth.perceive(truth_obs(*START, 0.0)))
    # odometry believes it is 2 m further east and turned 0.3 rad left
    odom = (START[0] + 2.0, START[1], 0.3)
    result = drifted.perceive(truth_obs(*START, 0.0, odom=odom))
    np.testing.assert_array_equal(
        result.route.route_xy, truth.perceive(truth_obs(*START, 0.0)).route.route_xy
    )
    g = drifted.update(result)
    assert g.heading_rad == pytest.approx(math.remainder(g_truth.heading_rad + 0.3, 2.0 * math.pi))


def test_oracle_route_reaches_the_goal_in_a_short_episode(world) -> None:
    def run():
        p = make_policy(
            "oracle-route",
            SimPerception(world, np.random.default_rng(1)),
            platform="scout_mini",
            rng=np.random.default_rng(2),
            world=world,
            goal_index=0,
        )
        return run_episode(world, EPISODE, p, np.random.default_rng(3), SHORT), p

    result, p = run()
    assert result.termination == "success" and result.final_distance_m < 3.0
    xy = result.positions
    assert xy[:, 1].max() > GAP_Y  # round the wall
    assert result.path_length_m < 1.1 * 108.0
    assert {s.mode for s in result.steps} == {"none", "oracle"}
    assert p.stats.steps == result.perception_updates and p.stats.perception_failures == 0
    again, _ = run()
    assert [s.xy_m for s in again.steps] == [s.xy_m for s in result.steps]


# -- TARIC with oracle exploration --------------------------------------------------------------


def test_taric_oracle_exploration_acts_on_the_route_direction(world) -> None:
    perception = ScriptedPerception()  # no goal in view: the exploration bearing drives
    p = reference("taric-oracle-exploration", world, perception)
    assert isinstance(p, TaricOracleExplorationPolicy) and isinstance(p, TaricPolicy)
    obs = truth_obs(*START, 0.3)
    result = p.perceive(obs)
    assert perception.calls == ["exploration", "goal", "sectors"]  # TARIC's calls, unchanged
    direction = p.oracle.direction(p.oracle.capture(obs))
    assert result.exploration_bearing_rad == direction
    guidance = p.update(result)
    assert guidance.mode == "exploration" and guidance.bearing_rad == direction
    # plain TARIC on the same frame explores along the tiles' bearing instead
    taric = make_policy("taric", ScriptedPerception(), platform="scout_mini", rng=np.random.default_rng(0))
    taric.reset(INSTRUCTION)
    plain = taric.act(obs)
    assert plain.mode == "exploration" and plain.bearing_rad != pytest.approx(direction)
    # the route direction from the start: north-east, towards the gap
    assert 0.3 < direction < 1.4


def test_taric_oracle_exploration_keeps_the_goal_cue(world) -> None:
    perception = ScriptedPerception(goal_visible=True, goal_in_world=np.array([40.0, 20.0, 1.0]))
    p = reference("taric-oracle-exploration", world, perception)
    guidance = p.act(truth_obs(*START, math.atan2(10.0, 20.0)))
    taric = make_policy(
        "taric", ScriptedPerception(goal_visible=True, goal_in_world=np.array([40.0, 20.0, 1.0])),
        platform="scout_mini", rng=np.random.default_rng(0),
    )  # fmt: skip
    taric.reset(INSTRUCTION)
    plain = taric.act(truth_obs(*START, math.atan2(10.0, 20.0)))
    assert guidance.mode == plain.mode == "goal" and guidance.bearing_rad == plain.bearing_rad


# -- the registry ---------------------------------------------------------------------------------


def test_references_are_methods_and_need_the_ground_truth(world) -> None:
    assert REFERENCES == ("oracle-route", "taric-oracle-exploration") and METHODS[-2:] == REFERENCES
    rng = np.random.default_rng(0)
    for name in REFERENCES:
        with pytest.raises(ValueError, match=f"{name} is a reference.*world=.*goal_index="):
            make_policy(name, ScriptedPerception(), platform="go1", rng=rng)
        with pytest.raises(ValueError, match="world= and goal_index="):
            make_policy(name, ScriptedPerception(), platform="go1", rng=rng, world=world)
        with pytest.raises(ValueError, match="goal_index must be in"):
            make_policy(name, ScriptedPerception(), platform="go1", rng=rng, world=world, goal_index=7)
        with pytest.raises(TypeError, match="world must be a World"):
            make_policy(name, ScriptedPerception(), platform="go1", rng=rng, world="wild", goal_index=0)
        p = make_policy(name, ScriptedPerception(), platform="go1", rng=rng, world=world, goal_index=0)
        assert p.name == name and p.config.traversability.tau_trav == 0.5


@pytest.mark.parametrize("name", [m for m in METHODS if m not in REFERENCES])
def test_no_other_method_accepts_the_ground_truth(world, name: str) -> None:
    rng = np.random.default_rng(0)
    for truth in ({"world": world, "goal_index": 0}, {"world": world}, {"goal_index": 0}):
        with pytest.raises(ValueError, match=f"{re.escape(name)} is not a reference"):
            make_policy(name, ScriptedPerception(), platform="go1", rng=rng, **truth)


def test_the_runner_gives_the_ground_truth_to_the_references_only(world, monkeypatch) -> None:
    from taric.eval import pool, runner
    from taric.policies import make_policy as real

    given = {}

    def recording(name, perception, **kwargs):
        given[name] = set(kwargs)
        return real(name, perception, **kwargs)

    monkeypatch.setattr(pool, "_policy_registry", lambda: (METHODS, recording))
    monkeypatch.setattr(runner._CACHE, "world", lambda spec, scene: world)
    config = runner.BenchmarkConfig(scenes=("wild",), episode=SHORT, seeds=(0,), n_episodes=1)
    episode = Episode(**{**EPISODE.to_dict(), "scene": "wild"})
    for name in METHODS:
        unit = runner.prepare_unit(runner.Task(config, name, 0, episode))
        assert (unit.policy.name, unit.world) == (name, world)
        assert not hasattr(unit.policy, "oracle") or name in REFERENCES
    for name in METHODS:
        truth = {"world", "goal_index"} & given[name]
        assert truth == ({"world", "goal_index"} if name in REFERENCES else set()), name
    assert given["taric"] == {"platform", "rng"}


def test_the_route_field_cache_keeps_every_goal_of_two_scenes_and_evicts_the_least_recent() -> None:
    from collections import OrderedDict

    from taric.policies import reference

    # the protocol cycles through 2 scenes x 3 goals (three POIs a scene: tests/test_scenes.py),
    # episode by episode: every field must stay
    assert reference._FIELD_CACHE_SIZE >= 6
    cache: OrderedDict = OrderedDict()
    builds: list[int] = []

    def build(key: int):
        return lambda: builds.append(key) or f"field {key}"

    for key in [0, 1, 2, 0, 3]:
        assert reference._cached(cache, (key,), build(key), 3) == f"field {key}"
    assert builds == [0, 1, 2, 3]  # 0 was a hit
    assert list(cache) == [(2,), (0,), (3,)]  # 1 was the least recently used
