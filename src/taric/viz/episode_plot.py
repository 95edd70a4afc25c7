"""A picture of one simulated episode, as in the paper's real-world trajectory figure.

The map is the world's terrain colours seen from above; the trajectory is blue where the goal was
visible (cue-available) and red where it was not (cue-free); the start is a circle, the goal a star,
a failure a cross; a legend names the terrain classes in view (the map's colours). Below it, a strip
of ego views with the perception annotated (exploration tiles dashed, goal tiles solid, focus pixel,
traversability band), each captioned (``ego_captions``: when it was taken and what the navigator did).
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.patches import Patch
from PIL import Image

from taric.sim.world import COLOURS, TERRAIN, Terrain, World

__all__ = ["plot_episode", "terrain_image"]


def terrain_image(world: World, max_side_px: int = 1000) -> np.ndarray:
    """(rows, cols, 3) top view of the terrain colours, strided down to ``max_side_px``."""
    stride = max(1, int(np.ceil(max(world.shape) / max_side_px)))
    classes = world.terrain[::stride, ::stride]
    image = COLOURS[classes].astype(np.float32)
    objects = world.object_id[::stride, ::stride]
    for index in np.unique(objects[objects >= 0]):
        image[objects == index] = world.objects[index].colour
    return image.astype(np.uint8)


def _terrain_in_view(world: World, low: np.ndarray, high: np.ndarray) -> list[Terrain]:
    """The terrain classes with cells inside the map window [low, high] (metres), in class order."""
    (c0, r0), (c1, r1) = (
        np.clip(
            ((np.asarray(p) - world.origin_m) / world.cell_m).astype(int), 0, [world.shape[1], world.shape[0]]
        )
        for p in (low, high)
    )
    window = world.terrain[r0 : max(r1, r0 + 1), c0 : max(c1, c0 + 1)]
    present = np.bincount(window.ravel(), minlength=256) > 0
    return [t for t in Terrain if present[t]]


def plot_episode(
    world: World,
    positions_xy: np.ndarray,
    visible: np.ndarray,
    goal_xy: Sequence[float],
    path: str | Path,
    *,
    title: str = "",
    success: bool = False,
    ego_views: Sequence[Image.Image] = (),
    ego_captions: Sequence[str] = (),
    margin_m: float = 80.0,
) -> Path:
    """Write the episode figure to ``path`` (PNG); ``ego_captions``, if given, one per ego view."""
    positions = np.asarray(positions_xy, dtype=np.float64).reshape(-1, 2)
    visible = np.asarray(visible, dtype=bool)
    n_views = len(ego_views)
    if ego_captions and len(ego_captions) != n_views:
        raise ValueError(
            f"ego_captions must have one caption per ego view ({n_views}), got {len(ego_captions)}"
        )
    figure = plt.figure(figsize=(10, 10 if n_views else 8), dpi=110)
    grid = figure.add_gridspec(2 if n_views else 1, max(n_views, 1), height_ratios=[3, 1] if n_views else [1])
    axes = figure.add_subplot(grid[0, :])
    extent = (
        world.origin_m[0],
        world.origin_m[0] + world.size_m[0],
        world.origin_m[1],
        world.origin_m[1] + world.size_m[1],
    )
    axes.imshow(terrain_image(world), origin="lower", extent=extent, interpolation="nearest")
    if len(positions) > 1:
        segments = np.stack([positions[:-1], positions[1:]], axis=1)
        colours = np.where(visible[:-1, None], [[0.1, 0.3, 1.0, 1.0]], [[0.9, 0.1, 0.1, 1.0]])
        # matplotlib's stubs ask for a Sequence of segments; its (N, 2, 2) array form works the same
        axes.add_collection(LineCollection(segments, colors=colours, linewidths=2.5))  # type: ignore[arg-type]
    axes.plot(*positions[0], "o", color="white", markeredgecolor="black", markersize=10, label="start")
    axes.plot(*goal_xy, "*", color="gold", markeredgecolor="black", markersize=18, label="goal")
    if not success and len(positions):
        axes.plot(*positions[-1], "x", color="black", markersize=14, markeredgewidth=3, label="failure")
    everything = np.vstack([positions, np.asarray(goal_xy)[None, :2]])
    low, high = everything.min(axis=0) - margin_m, everything.max(axis=0) + margin_m
    axes.set_xlim(low[0], high[0])
    axes.set_ylim(low[1], high[1])
    axes.set_xlabel("x east (m)")
    axes.set_ylabel("y north (m)")
    axes.plot([], [], color=(0.1, 0.3, 1.0), label="cue-available")
    axes.plot([], [], color=(0.9, 0.1, 0.1), label="cue-free")
    route_legend = axes.legend(loc="upper left", fontsize=8, framealpha=0.6)
    axes.add_artist(route_legend)
    shown = _terrain_in_view(world, low, high)
    axes.legend(
        handles=[
            Patch(facecolor=COLOURS[t] / 255.0, edgecolor="black", label=TERRAIN[t].name) for t in shown
        ],
        loc="lower right",
        fontsize=7,
        framealpha=0.7,
        title="terrain",
        title_fontsize=7,
    )
    axes.set_title("\n".join(textwrap.fill(line, 120) for line in title.splitlines()), fontsize=9)
    for i, view in enumerate(ego_views):
        ego = figure.add_subplot(grid[1, i])
        ego.imshow(np.asarray(view))
        ego.set_axis_off()
        if ego_captions:
            ego.set_title(ego_captions[i], fontsize=7)
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    plt.close(figure)
    return path
