"""Versioned episode-set files: generation by the protocol, round trips, validation against the world."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from taric.eval.episode_sets import (
    EpisodeSet,
    EpisodeSetParams,
    episode_digest,
    extend_episode_set,
    load_episode_set,
    make_episode_set,
    save_episode_set,
    validate_episode_set,
)
from taric.sim.episodes import sample_episode, save_episodes
from taric.sim.routes import traversable_mask
from taric.sim.scenes import load_scene

PARAMS = EpisodeSetParams(seed=3, min_distance_m=100.0, max_distance_m=250.0)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    return load_scene("wild", 0, size_m=600.0, cache_dir=tmp_path_factory.mktemp("scenes"))


@pytest.fixture(scope="module")
def episode_set(world):
    return make_episode_set(world, "scout_mini", 4, PARAMS)


def test_generated_set_follows_the_protocol(world, episode_set):
    free = traversable_mask(world, "scout_mini")
    assert [e.index for e in episode_set.episodes] == [0, 1, 2, 3]
    for episode in episode_set.episodes:
        assert episode.goal_index in world.pois
        start = np.array(episode.start_xy_yaw[:2])
        goal = np.array(world.objects[episode.goal_index].position_m[:2])
        assert 100.0 <= np.linalg.norm(start - goal) <= 250.0
        assert free[world.cell_of(start)]
        assert episode.instruction and episode.shortest_path_m >= np.linalg.norm(start - goal) - 3.0
    summary = episode_set.summary()
    assert summary["n_episodes"] == 4
    assert summary["cue_available_starts"] + summary["cue_free_starts"] == 4
    assert summary["cue_available_starts"] == sum(e.cue_available_start for e in episode_set.episodes)
    assert sum(summary["goals"].values()) == 4


def test_episode_i_depends_on_set_seed_and_index_only(world, episode_set):
    again = sample_episode(
        world,
        "scout_mini",
        2,
        PARAMS.seed,
        min_distance_m=100.0,
        max_distance_m=250.0,
        config=PARAMS.episode_config(),
    )
    assert again == episode_set.episodes[2]
    small = make_episode_set(world, "scout_mini", 2, PARAMS)
    assert small.episodes == episode_set.episodes[:2]
    grown = extend_episode_set(small, world, 4)
    assert grown == episode_set and grown.digest == episode_set.digest
    assert extend_episode_set(grown, world, 3) is grown  # never shrinks


def test_round_trip_keeps_episodes_params_and_digest(tmp_path, world, episode_set):
    path = save_episode_set(episode_set, tmp_path / "sets" / "wild.json")
    data = json.loads(path.read_text())
    assert data["format"] == "taric-episode-set" and data["version"] == 1
    assert data["params"]["seed"] == 3 and data["params"]["min_distance_m"] == 100.0
    assert data["summary"]["n_episodes"] == 4
    loaded = load_episode_set(path, world)
    assert loaded == episode_set
    assert loaded.params == PARAMS and loaded.digest == episode_set.digest
    assert loaded.source == str(path)


def test_edited_file_is_refused_unless_the_digest_is_removed(tmp_path, world, episode_set):
    path = save_episode_set(episode_set, tmp_path / "wild.json")
    data = json.loads(path.read_text())
    data["episodes"][1]["instruction"] = "Go to the moon."
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="digest"):
        load_episode_set(path)
    del data["digest"]
    path.write_text(json.dumps(data))
    assert load_episode_set(path, world).episodes[1].instruction == "Go to the moon."


def test_plain_list_of_a_user_is_accepted(tmp_path, world, episode_set):
    path = save_episodes(list(episode_set.episodes[:3]), tmp_path / "mine.json")
    loaded = load_episode_set(path, world)
    assert loaded.episodes == episode_set.episodes[:3]
    assert loaded.params is None and loaded.scene == "wild"
    with pytest.raises(ValueError, match="no generation parameters"):
        extend_episode_set(loaded, world, 5)


def test_digest_is_per_episode_content(episode_set):
    first = episode_set.episodes[0]
    assert episode_digest(first) == episode_digest(replace(first))
    assert episode_digest(first) != episode_digest(replace(first, instruction=first.instruction + " Now."))
    assert len(episode_digest(first)) == 16


def test_head_takes_the_first_episodes_or_refuses(episode_set):
    assert episode_set.head(2) == episode_set.episodes[:2]
    with pytest.raises(ValueError, match="has 4 episodes, 9 asked for"):
        episode_set.head(9)
    with pytest.raises(ValueError, match="n must be"):
        episode_set.head(-1)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"scene_seed": 7}, "seed 7"),
        ({"goal_index": 10_000}, "goal index out of range"),
        ({"start_xy_yaw": (-50.0, 10.0, 0.0)}, "outside the world"),
        ({"shortest_path_m": math.inf}, "shortest_path_m"),
        ({"instruction": "  "}, "must not be empty"),
    ],
)
def test_validation_names_the_bad_episode(world, episode_set, change, message):
    bad = replace(episode_set.episodes[1], **change)
    scene_seed = change.get("scene_seed", 0)
    episodes = (*episode_set.episodes[:1], bad) if scene_seed == 0 else (bad,)
    candidate = EpisodeSet(scene="wild", scene_seed=scene_seed, platform="scout_mini", episodes=episodes)
    with pytest.raises(ValueError, match=message):
        validate_episode_set(candidate, world)


def test_start_on_water_is_refused(world, episode_set):
    rows, cols = np.nonzero(world.terrain == 4)  # Terrain.WATER
    xy = world.cell_center(rows[len(rows) // 2], cols[len(cols) // 2])
    bad = replace(episode_set.episodes[0], start_xy_yaw=(float(xy[0]), float(xy[1]), 0.0))
    candidate = EpisodeSet(scene="wild", scene_seed=0, platform="scout_mini", episodes=(bad,))
    with pytest.raises(ValueError, match="not on ground a scout_mini may occupy"):
        validate_episode_set(candidate, world)


def test_set_for_another_world_size_is_refused(tmp_path, world, episode_set):
    other = replace(episode_set, world_size_m=(1600.0, 1600.0))
    with pytest.raises(ValueError, match="made for a world of"):
        validate_episode_set(other, world)


def test_set_with_the_world_size_but_no_cell_size_is_refused(tmp_path, world, episode_set):
    # a file whose "world" gives size_m and no cell_m; this was a TypeError from math.isclose(None, ...)
    path = save_episode_set(episode_set, tmp_path / "set.json")
    data = json.loads(path.read_text())
    data["world"]["cell_m"] = None
    path.write_text(json.dumps(data))
    assert load_episode_set(path).world_cell_m is None
    with pytest.raises(ValueError, match=r"made for a world of .* with None m cells"):
        load_episode_set(path, world)


def test_constructor_refuses_mixed_or_repeated_episodes(world, episode_set):
    first = episode_set.episodes[0]
    with pytest.raises(ValueError, match="unique"):
        EpisodeSet(scene="wild", scene_seed=0, platform="scout_mini", episodes=(first, first))
    with pytest.raises(ValueError, match="go1"):
        EpisodeSet(scene="wild", scene_seed=0, platform="go1", episodes=(first,))
    with pytest.raises(ValueError, match="platform must be one of"):
        make_episode_set(world, "hovercraft", 1, PARAMS)


def test_bad_files_say_what_is_wrong(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        load_episode_set(tmp_path / "missing.json")
    (tmp_path / "a.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_episode_set(tmp_path / "a.json")
    (tmp_path / "b.json").write_text(json.dumps({"format": "taric-episode-set", "version": 99}))
    with pytest.raises(ValueError, match="version 99"):
        load_episode_set(tmp_path / "b.json")
    (tmp_path / "c.json").write_text(json.dumps([{"scene": "wild"}]))
    with pytest.raises(ValueError, match="entry 0 is not an episode"):
        load_episode_set(tmp_path / "c.json")
    with pytest.raises(ValueError, match="min_distance_m"):
        EpisodeSetParams(min_distance_m=900.0, max_distance_m=600.0)
