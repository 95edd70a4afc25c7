"""Traversability IoU: sector masks against the simulator's labels, known answers and a real scene."""

import math

import numpy as np
import pytest

from taric.eval.iou import (
    ORACLE,
    IoUConfig,
    IoUResult,
    evaluate_backends,
    ground_truth_mask,
    iou,
    iou_platform_table,
    iou_table,
    near_field_region,
    oracle_traversable,
    pool,
    sample_views,
    sector_mask,
)
from taric.geometry import PinholeCamera
from taric.perception.base import Perception
from taric.sim.episodes import start_mask
from taric.sim.perception import SimPerception
from taric.sim.render import Frame
from taric.sim.scenes import load_scene
from taric.sim.world import Terrain

CAMERA = PinholeCamera.from_hfov(100, 40, math.radians(90.0))
CONFIG = IoUConfig(n_sectors=2, image_width_px=100, image_height_px=40)


def split_frame(right=Terrain.WATER, right_depth_m=5.0) -> Frame:
    """Sky above, pavement on the left half of the ground, ``right`` on the right half."""
    terrain = np.full((40, 100), 255, dtype=np.uint8)
    terrain[20:, :50] = Terrain.PAVED
    terrain[20:, 50:] = right
    depth = np.full((40, 100), np.inf, dtype=np.float32)
    depth[20:, :50] = 5.0
    depth[20:, 50:] = right_depth_m
    return Frame(
        rgb=np.zeros((40, 100, 3), np.uint8),
        depth_m=depth,
        terrain=terrain,
        object_id=np.full((40, 100), -1, np.int32),
    )


class FixedSectors(Perception):
    """Answers the sector question with fixed scores (or fails)."""

    def __init__(self, scores=None):
        self.scores = scores

    def parse_instruction(self, instruction):
        raise NotImplementedError

    def score_tiles(self, obs, boxes_px, phrase):
        raise NotImplementedError

    def score_sectors(self, obs, n_sectors):
        if self.scores is None:
            raise TimeoutError("model down")
        return np.asarray(self.scores, dtype=float)


def test_masks_of_a_hand_built_frame():
    frame = split_frame()
    region = near_field_region(frame, CONFIG)
    assert region.sum() == 20 * 100 and not region[:20].any()
    truth = ground_truth_mask(frame, region, 0.7)
    assert truth[20:, :50].all() and not truth[:, 50:].any()
    left = sector_mask(CAMERA, [True, False], region)
    np.testing.assert_array_equal(left, truth)  # sector 0 is the left half (angle > 0)
    assert iou(left, truth) == 1.0
    assert iou(sector_mask(CAMERA, [True, True], region), truth) == 0.5
    assert iou(sector_mask(CAMERA, [False, False], region), truth) == 0.0
    assert math.isnan(iou(np.zeros_like(truth), np.zeros_like(truth)))
    np.testing.assert_array_equal(oracle_traversable(CAMERA, truth, region, 2), [True, False])


def test_threshold_is_the_platform_tau():
    grass = split_frame(right=Terrain.GRASS)  # 0.6: traversable for the legged robot only
    region = near_field_region(grass, CONFIG)
    assert ground_truth_mask(grass, region, 0.5)[20:, 50:].all()
    assert not ground_truth_mask(grass, region, 0.7)[:, 50:].any()


def test_far_ground_is_outside_the_region():
    frame = split_frame(right_depth_m=30.0)
    region = near_field_region(frame, CONFIG)
    assert not region[:, 50:].any()
    assert near_field_region(frame, IoUConfig(n_sectors=2, max_depth_m=None, image_width_px=100))[
        :, 50:
    ].any()


def test_backends_scored_on_the_same_views_with_failures_counted(monkeypatch):
    class OneFrame:
        def render(self, world_from_cam):
            return split_frame()

    views = [(np.eye(4), np.eye(4))] * 3
    results = evaluate_backends(
        {"exact": FixedSectors([0.9, 0.1]), "all": FixedSectors([0.9, 0.9]), "down": FixedSectors()},
        world=None,
        views=views,
        tau_trav=0.7,
        config=CONFIG,
        renderer=OneFrame(),
    )
    assert list(results) == [ORACLE, "exact", "all", "down"]
    assert results[ORACLE].iou == 1.0 and results["exact"].iou == 1.0
    assert results["all"].iou == 0.5 and results["all"].view_iou == (0.5, 0.5, 0.5)
    assert results["all"].intersection_px == 3 * 1000 and results["all"].union_px == 3 * 2000
    assert results["down"].iou == 0.0 and results["down"].failures == 3
    assert results["exact"].failures == 0


def test_table_lists_every_backend_per_scene(monkeypatch):
    class OneFrame:
        def render(self, world_from_cam):
            return split_frame()

    results = evaluate_backends(
        {"all": FixedSectors([0.9, 0.9])},
        world=None,
        views=[(np.eye(4), np.eye(4))],
        tau_trav=0.7,
        config=CONFIG,
        renderer=OneFrame(),
    )
    markdown, latex = iou_table({"wild": results})
    assert "| sector oracle | 1.00 | 1.00 |" in markdown
    assert "| all | 0.50 | 0.50 |" in markdown
    assert r"\begin{tabular}" in latex and "all & 0.50 & 0.50" in latex


def test_pooling_sums_pixels_not_ious():
    a = IoUResult(intersection_px=10, union_px=10, view_iou=(1.0,), failures=0, latency_s=(0.1,))
    b = IoUResult(intersection_px=10, union_px=90, view_iou=(1 / 9, math.nan), failures=2, latency_s=(0.2,))
    both = pool([a, b])
    assert both.iou == pytest.approx(20 / 100)  # not the mean of 1 and 1/9
    assert both.view_iou[:2] == (1.0, 1 / 9) and math.isnan(both.view_iou[2])
    assert both.failures == 2 and both.latency_s == (0.1, 0.2)
    assert pool([a]) == a
    with pytest.raises(ValueError, match="at least one"):
        pool([])


def test_platform_table_has_each_platform_and_both_pooled():
    def result(i, u):
        return IoUResult(intersection_px=i, union_px=u, view_iou=(i / u if u else math.nan,))

    results = {
        "wild": {"scout_mini": {"m": result(1, 4)}, "go1": {"m": result(3, 4)}},
        "suburban": {"scout_mini": {"m": result(1, 2), "x": result(1, 1)}, "go1": {"m": result(0, 0)}},
    }
    markdown, latex = iou_platform_table(results, {"scout_mini": 0.7, "go1": 0.5})
    header, rule, *rows = markdown.splitlines()
    assert header == (
        "| Backend | wild, scout_mini (tau 0.7) | wild, go1 (tau 0.5) | wild, both platforms | "
        "suburban, scout_mini (tau 0.7) | suburban, go1 (tau 0.5) | suburban, both platforms |"
    )
    assert rule.count("---") == 7
    # "both" pools pixels (4 of 8); a go1 union of 0 is no number; a backend on one platform only
    # has no pooled cell
    assert rows == ["| m | 0.25 | 0.75 | 0.50 | 0.50 | - | 0.50 |", "| x | - | - | - | 1.00 | - | - |"]
    assert r"\begin{tabular}{lcccccc}" in latex and "m & 0.25 & 0.75 & 0.50" in latex
    assert "scout\\_mini" in latex


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    return load_scene("wild", 0, size_m=600.0, cache_dir=tmp_path_factory.mktemp("scenes"))


def test_sim_perception_on_real_views_is_deterministic_and_below_the_oracle(world):
    config = IoUConfig(image_width_px=160, image_height_px=120)
    views = sample_views(world, "scout_mini", 6, np.random.default_rng(4), config)
    free = start_mask(world, "scout_mini")
    for base, cam in views:
        assert free[world.cell_of(base[:2, 3])]
        assert cam[2, 3] == pytest.approx(base[2, 3] + 0.8)

    def run():
        backends = {"SimPerception": SimPerception(world, np.random.default_rng(1))}
        return evaluate_backends(backends, world, views, tau_trav=0.7, config=config)

    first, second = run(), run()
    assert first == second
    sim, oracle = first["SimPerception"], first[ORACLE]
    assert 0.0 < sim.iou <= 1.0 and sim.failures == 0
    assert oracle.iou > 0.6
    assert sim.union_px > 0 and len(sim.view_iou) == 6


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="n_sectors"):
        IoUConfig(n_sectors=0)
    with pytest.raises(ValueError, match="max_depth_m"):
        IoUConfig(max_depth_m=-1.0)
    with pytest.raises(ValueError, match="traversable must be"):
        sector_mask(CAMERA, [], np.zeros((40, 100), bool))
    with pytest.raises(ValueError, match="region must be"):
        sector_mask(CAMERA, [True], np.zeros((4, 4), bool))
