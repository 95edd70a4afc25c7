"""Instructions in the paper's form from a route and what can be seen along it (paper Sec. IV-A).

An instruction reads "<verb> to the <goal>. <route description>, <finish>." where the finish clause
names the goal ("then reach the <goal>") and the route description names 2-4 landmarks that the
route passes, in the order it passes them, each as a clause ("pass the radio mast on your left",
"cross the stone bridge"). ``taric.perception.vlm.split_instruction`` recovers the goal phrase (after
"to the") and the exploration phrase (the route description without the finish clause), so the
exploration phrase never contains the goal, and ``make_instruction`` returns exactly that split.

Which landmarks (``landmark_coverage``, ``choose_landmarks``)
    Forward views are rendered along the route every ``step_m`` (10 m) with the episode camera,
    looking along the route (towards the route point ``look_m`` ahead). A landmark (kind
    "landmark": a solid, named structure; areas such as "the lawn" have no cells and are never
    named) *covers* a view when at least ``min_px`` (20) of its pixels are in it. Landmarks are then
    chosen greedily, each adding the most covered route length to those chosen, up to 4, while a
    choice adds coverage; the goal, its host structure (the library of "red library entrance") and
    any other part of that host are never named. They are given in the order of the view where each
    is largest, which is where the robot is about to pass it; left or right is the side of the
    route at its closest approach.

Terrain words (``discriminating_terrain``)
    A "follow the <dirt path | paved road>" clause leads the description only where it
    discriminates: the route runs on that class for at least half its length while the class covers
    less than 10 % of the scene (Wild's dirt paths do; Suburban's roads and sidewalks, on every
    heading, do not). Without any visible landmark, the clause of the route's dominant terrain is
    used, so that a description is never empty.
"""

from __future__ import annotations

import math
import re
from typing import cast

import numpy as np
from numpy.typing import NDArray

from taric.geometry import forward_camera_pose, pose_from_xy_yaw
from taric.perception.vlm import split_instruction
from taric.sim.routes import Route
from taric.sim.world import TERRAIN, Terrain, World

__all__ = [
    "FINISH_CLAUSES",
    "LandmarkCoverage",
    "choose_landmarks",
    "discriminating_terrain",
    "excluded_names",
    "landmark_coverage",
    "make_instruction",
]

VERBS = ("Deliver the package", "Bring the parcel", "Take the box", "Carry the letter", "Go", "Walk")
FINISH_CLAUSES = ("then reach the {goal}", "then you will find the {goal}", "and finally reach the {goal}")
MIN_LANDMARK_PX = 20
MAX_LANDMARKS = 4
_CROSS = ("bridge", "footbridge", "crossing", "ford")
_THROUGH = ("woods", "wood", "forest", "grove", "orchard", "trees", "park", "plaza", "square", "gate")
_FOLLOW = (
    "river", "stream", "canal", "creek", "shore", "fence", "wall", "hedge",
    "road", "path", "trail", "street", "avenue", "lane", "track",
)  # fmt: skip
_AREA = ("lawn", "field", "meadow", "garden", "pasture", "grass", "hill", "slope")
_PUNCTUATION = re.compile(r"[.,;:!?]")
_ARTICLE = re.compile(r"^(?:the|a|an)\s+", re.IGNORECASE)


def _bare_name(name: str) -> str:
    """Whitespace-normalised name without a leading article."""
    return _ARTICLE.sub("", " ".join(str(name).split()))


def _landmark_clause(name: str, side: int, rng: np.random.Generator) -> tuple[str, str]:
    """(instruction clause, exploration phrase) for passing one landmark, by the words of its name."""
    words = set(name.lower().split())
    if words.intersection(_CROSS):
        return f"cross the {name}", f"across the {name}"
    if words.intersection(_THROUGH):
        return f"go through the {name}", f"through the {name}"
    if words.intersection(_FOLLOW):
        verb = ("walk along", "follow")[int(rng.integers(2))]
        return f"{verb} the {name}", f"along the {name}"
    if words.intersection(_AREA):
        if side == 0:
            return f"cross the {name}", f"across the {name}"
        return f"walk along the {name}", f"along the {name}"
    verb = ("pass", "go past", "walk by")[int(rng.integers(3))]
    where = {1: " on your left", -1: " on your right"}.get(side, "")
    return f"{verb} the {name}{where}", f"past the {name}"


def _dominant_terrain(world: World, route: Route) -> tuple[Terrain, float]:
    dense, _ = _densify(route.points_xy, world.cell_m)
    counts = np.bincount(world.terrain_at(dense), minlength=len(Terrain))
    best = int(np.argmax(counts))
    return Terrain(best), float(counts[best] / counts.sum())


def _terrain_clause(terrain: Terrain) -> tuple[str, str]:
    name = TERRAIN[terrain].name
    if terrain in (Terrain.PAVED, Terrain.DIRT):
        return f"follow the {name}", name
    if terrain == Terrain.BRIDGE:
        return f"cross the {name}", f"across the {name}"
    return f"walk across the {name}", f"across the {name}"


def _densify(points: NDArray[np.float64], step_m: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points every <= ``step_m`` along the polyline and their arc lengths."""
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    if along[-1] <= 0.0:
        return points[:1], along[:1]
    samples = np.linspace(0.0, along[-1], math.ceil(along[-1] / step_m) + 1)
    dense = np.stack([np.interp(samples, along, points[:, i]) for i in (0, 1)], axis=-1)
    return dense, samples


class LandmarkCoverage:
    """Pixels of each landmark in the forward views along a route."""

    def __init__(
        self,
        along_m: NDArray[np.float64],
        points_xy: NDArray[np.float64],
        indices: list[int],
        pixels: NDArray,
    ) -> None:
        self.along_m = along_m
        """(S,) arc length of each view."""
        self.points_xy = points_xy
        """(S, 2) where each view was taken."""
        self.indices = indices
        """(L,) indices into ``world.objects`` of the landmarks."""
        self.pixels = pixels
        """(S, L) pixels of each landmark in each view."""

    def covered(self, chosen: list[int], min_px: int = MIN_LANDMARK_PX) -> NDArray[np.bool_]:
        """(S,) views in which at least one of ``chosen`` (object indices) has ``min_px`` pixels."""
        columns = [self.indices.index(i) for i in chosen]
        if not columns:
            return np.zeros(len(self.along_m), dtype=bool)
        # (S,): numpy's stubs type any(axis=...) as a scalar or an array, whatever the input's shape
        return cast(NDArray[np.bool_], (self.pixels[:, columns] >= min_px).any(axis=1))

    def covered_share(self, chosen: list[int], min_px: int = MIN_LANDMARK_PX) -> float:
        """Share of the views (route length) covered by ``chosen``."""
        return float(self.covered(chosen, min_px).mean()) if len(self.along_m) else 0.0


def landmark_coverage(
    world: World,
    route: Route,
    renderer,
    camera_height_m: float,
    *,
    step_m: float = 10.0,
    look_m: float = 10.0,
) -> LandmarkCoverage:
    """Render forward views along ``route`` (``renderer``: a ``taric.sim.render.Renderer`` of
    ``world``) and count each landmark's pixels in each."""
    indices = [i for i, o in enumerate(world.objects) if o.kind == "landmark"]
    dense, along = _densify(route.points_xy, step_m)
    if len(dense) > 1:
        dense, along = dense[:-1], along[:-1]  # the last view stands on the goal
    fine, fine_along = _densify(route.points_xy, 1.0)
    lookup = np.zeros(world.object_id.max() + 2 if world.object_id.size else 1, dtype=np.int64)
    lookup[:] = -1
    for column, index in enumerate(indices):
        if index + 1 < len(lookup):
            lookup[index + 1] = column
    pixels = np.zeros((len(dense), len(indices)), dtype=np.int64)
    for s, (point, a) in enumerate(zip(dense, along, strict=True)):
        ahead = fine[min(int(np.searchsorted(fine_along, a + look_m)), len(fine) - 1)]
        direction = ahead - point
        yaw = math.atan2(direction[1], direction[0]) if np.any(direction) else 0.0
        base = pose_from_xy_yaw(float(point[0]), float(point[1]), yaw, float(world.ground_at(point)))
        frame = renderer.render(forward_camera_pose(base, camera_height_m), rgb=False)
        ids = np.asarray(frame.object_id).ravel()
        ids = ids[ids >= 0]
        if ids.size and indices:
            columns = lookup[np.minimum(ids + 1, len(lookup) - 1)]
            columns = columns[columns >= 0]
            pixels[s] = np.bincount(columns, minlength=len(indices))
    return LandmarkCoverage(along, dense, indices, pixels)


def excluded_names(world: World, goal_index: int) -> frozenset[int]:
    """Objects an instruction to ``goal_index`` never names: the goal, its host and the host's parts."""
    goal = world.objects[goal_index]
    excluded = {goal_index}
    if goal.part_of >= 0:
        excluded.add(goal.part_of)
        excluded.update(i for i, o in enumerate(world.objects) if o.part_of == goal.part_of)
    return frozenset(excluded)


def choose_landmarks(
    coverage: LandmarkCoverage,
    exclude: frozenset[int] = frozenset(),
    *,
    max_landmarks: int = MAX_LANDMARKS,
    min_px: int = MIN_LANDMARK_PX,
) -> list[int]:
    """Greedy maximum coverage (module docstring); object indices in the order the route passes them."""
    seen = coverage.pixels >= min_px
    candidates = [c for c, i in enumerate(coverage.indices) if i not in exclude and seen[:, c].any()]
    covered = np.zeros(len(coverage.along_m), dtype=bool)
    chosen: list[int] = []
    while candidates and len(chosen) < max_landmarks:
        gains = [int((seen[:, c] & ~covered).sum()) for c in candidates]
        best = int(np.argmax(gains))
        if gains[best] == 0:
            break
        column = candidates.pop(best)
        chosen.append(column)
        covered |= seen[:, column]
    chosen.sort(key=lambda c: (int(np.argmax(coverage.pixels[:, c])), c))
    return [coverage.indices[c] for c in chosen]


def discriminating_terrain(world: World, route: Route) -> Terrain | None:
    """The path class a "follow the ..." clause may name (module docstring), or None."""
    terrain, share = _dominant_terrain(world, route)
    if terrain not in (Terrain.PAVED, Terrain.DIRT) or share < 0.5:
        return None
    scene_share = float(np.mean(world.terrain == terrain))
    return terrain if scene_share < 0.1 else None


def _side(world: World, route: Route, index: int) -> int:
    """+1 when the landmark is left of the route at its closest approach, -1 right, 0 touching."""
    dense, _ = _densify(route.points_xy, world.cell_m)
    rows, cols = np.nonzero(world.object_id == index)
    cells = world.cell_center(rows, cols).reshape(-1, 2)
    if len(cells) == 0 or len(dense) < 2:
        return 0
    distance = np.linalg.norm(dense[:, None, :] - cells[None, :: max(1, len(cells) // 64), :], axis=2)
    at, cell = map(int, np.unravel_index(int(np.argmin(distance)), distance.shape))
    if distance[at, cell] <= 1.5:
        return 0
    tangent = dense[min(at + 1, len(dense) - 1)] - dense[max(at - 1, 0)]
    offset = cells[:: max(1, len(cells) // 64)][cell] - dense[at]
    return int(np.sign(tangent[0] * offset[1] - tangent[1] * offset[0]))


def make_instruction(
    world: World,
    goal_index: int,
    route: Route,
    rng: np.random.Generator | int | None,
    coverage: LandmarkCoverage | None = None,
) -> tuple[str, str, str]:
    """(instruction, goal phrase, exploration phrase) for ``route`` to ``world.objects[goal_index]``.

    ``coverage`` (``landmark_coverage`` of the route) chooses the landmarks; without it none are
    named. The phrases are ``split_instruction(instruction)``'s. Deterministic given ``rng``.
    """
    if not 0 <= goal_index < len(world.objects):
        raise ValueError(f"goal_index must be in [0, {len(world.objects)}), actual value: {goal_index}")
    goal = _bare_name(world.objects[goal_index].name)
    if not goal or _PUNCTUATION.search(goal):
        raise ValueError(
            "the goal's name must be non-empty without .,;:!?, actual value: "
            f"{world.objects[goal_index].name!r}"
        )
    rng = np.random.default_rng(rng)
    named = [] if coverage is None else choose_landmarks(coverage, excluded_names(world, goal_index))
    parts = []
    terrain = discriminating_terrain(world, route)
    if terrain is None and not named:
        terrain = _dominant_terrain(world, route)[0]
    if terrain is not None:
        parts.append(_terrain_clause(terrain)[0])
    for index in named:
        clause, _ = _landmark_clause(_bare_name(world.objects[index].name), _side(world, route, index), rng)
        if parts and clause.startswith("follow ") and parts[-1].startswith("follow "):
            clause = "walk along " + clause.removeprefix("follow ")
        parts.append(clause)
    verb = VERBS[int(rng.integers(len(VERBS)))]
    finish = FINISH_CLAUSES[int(rng.integers(len(FINISH_CLAUSES)))].format(goal=goal)
    description = ", ".join([*parts, finish])
    instruction = f"{verb} to the {goal}. {description[0].upper()}{description[1:]}."
    phrases = split_instruction(instruction)
    return instruction, phrases.goal, phrases.exploration
