"""The 2.5D raster world of the simulator: terrain classes, heights, objects, platforms.

A ``World`` is a grid of square cells (``cell_m``, 0.5 m by default) in the world frame (x east, y
north): cell (row, col) covers x in [origin_x + col * cell_m, + cell_m) and y in
[origin_y + row * cell_m, + cell_m), so row grows northwards. Every cell has a terrain class, a
ground height ``ground_m`` and a top height ``top_m >= ground_m``: the column between them is
solid (a building, a tree, a curb, a bush), so the renderer sees an extruded column and the robot
cannot pass through it. ``object_id`` names the object a cell belongs to (-1 for none); objects carry
a name, a kind, a colour and the words an instruction may use for them.

Ground-truth traversability follows the paper's prompt anchors (Sec. III-A.3): firm flat surfaces a
wheeled robot needs >= 0.7, low grass and small bumps a legged robot can cross ~0.5-0.7, water,
walls and drops 0. Each platform can physically enter a set of classes at a speed factor; entering any
other class is a takeover (the episode fails).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from enum import IntEnum
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "NO_OBJECT",
    "PLATFORMS",
    "TERRAIN",
    "Platform",
    "Terrain",
    "TerrainInfo",
    "World",
    "WorldObject",
]

NO_OBJECT = -1


class Terrain(IntEnum):
    """Terrain classes of a cell (uint8 in the grid)."""

    PAVED = 0
    """Paved road or sidewalk."""
    DIRT = 1
    """Packed dirt or gravel path."""
    GRASS = 2
    """Low grass, lawn."""
    ROUGH = 3
    """Rough, rocky or uneven ground."""
    WATER = 4
    BUILDING = 5
    TREE = 6
    BUSH = 7
    CURB = 8
    """A 10-20 cm step between road and sidewalk."""
    BRIDGE = 9
    """A paved deck over water."""


@dataclass(frozen=True)
class TerrainInfo:
    """Per-class facts: ground-truth traversability, render colour, default column height."""

    name: str
    traversability: float
    colour: tuple[int, int, int]
    height_m: float
    """Height of the solid column above the ground (0 for flat classes)."""


TERRAIN: dict[Terrain, TerrainInfo] = {
    Terrain.PAVED: TerrainInfo("paved road", 0.95, (128, 128, 132), 0.0),
    Terrain.DIRT: TerrainInfo("dirt path", 0.8, (160, 130, 90), 0.0),
    Terrain.GRASS: TerrainInfo("grass", 0.6, (90, 150, 60), 0.0),
    Terrain.ROUGH: TerrainInfo("rough ground", 0.35, (120, 105, 95), 0.0),
    Terrain.WATER: TerrainInfo("water", 0.0, (60, 100, 170), 0.0),
    Terrain.BUILDING: TerrainInfo("building", 0.0, (185, 175, 160), 12.0),
    Terrain.TREE: TerrainInfo("tree", 0.0, (40, 95, 40), 8.0),
    Terrain.BUSH: TerrainInfo("bush", 0.1, (60, 120, 50), 1.2),
    Terrain.CURB: TerrainInfo("curb", 0.3, (170, 170, 170), 0.15),
    Terrain.BRIDGE: TerrainInfo("bridge", 0.9, (140, 110, 80), 0.0),
}

#: (n_classes,) arrays for vectorised and numba code.
TRAVERSABILITY = np.array([TERRAIN[t].traversability for t in Terrain], dtype=np.float32)
COLOURS = np.array([TERRAIN[t].colour for t in Terrain], dtype=np.uint8)


@dataclass(frozen=True)
class Platform:
    """What a robot can physically enter, and how fast (a factor of its top speed) per class."""

    name: str
    max_speed_mps: float
    max_turn_rate_radps: float
    radius_m: float
    speed_factor: dict[Terrain, float]
    """Classes the platform can enter, with their speed factors; every other class is a takeover."""

    def can_enter(self) -> NDArray[np.bool_]:
        """(n_classes,) mask of enterable classes."""
        return np.array([t in self.speed_factor for t in Terrain])

    def speed_factors(self) -> NDArray[np.float32]:
        """(n_classes,) speed factors, 0 where the platform cannot go."""
        return np.array([self.speed_factor.get(t, 0.0) for t in Terrain], dtype=np.float32)


PLATFORMS: dict[str, Platform] = {
    "scout_mini": Platform(
        name="scout_mini",
        max_speed_mps=1.5,
        max_turn_rate_radps=1.0,
        radius_m=0.35,
        speed_factor={Terrain.PAVED: 1.0, Terrain.DIRT: 0.8, Terrain.BRIDGE: 1.0, Terrain.GRASS: 0.5},
    ),
    "go1": Platform(
        name="go1",
        max_speed_mps=1.2,
        max_turn_rate_radps=1.2,
        radius_m=0.3,
        speed_factor={
            Terrain.PAVED: 1.0,
            Terrain.DIRT: 1.0,
            Terrain.BRIDGE: 1.0,
            Terrain.GRASS: 0.9,
            Terrain.ROUGH: 0.6,
            Terrain.CURB: 0.8,
        },
    ),
}


@dataclass(frozen=True)
class WorldObject:
    """A named thing in the world: a point of interest, a distractor, a landmark, a building."""

    name: str
    """e.g. "red library entrance"."""
    kind: str
    """"poi", "distractor", "landmark", "building", "tree", ..."""
    position_m: tuple[float, float, float]
    """A representative point (x, y, z) in the world, e.g. the goal point of a POI."""
    colour: tuple[int, int, int]
    words: tuple[str, ...] = ()
    """Words an instruction may use for it (for sim-grounded scoring)."""
    part_of: int = -1
    """Index of the structure this object is a part of (the library of "red library entrance", the
    wall of a gate), -1 for none. A part is recognised together with its host: at range a model sees
    the library, not the door (``taric.sim.perception``); the goal point stays the part's."""


@dataclass(eq=False)
class World:
    """The raster world; arrays are (rows, cols), row 0 at ``origin_y``."""

    name: str
    seed: int
    cell_m: float
    origin_m: tuple[float, float]
    terrain: NDArray[np.uint8]
    ground_m: NDArray[np.float32]
    top_m: NDArray[np.float32]
    object_id: NDArray[np.int32]
    objects: list[WorldObject] = field(default_factory=list)

    def __post_init__(self) -> None:
        shape = self.terrain.shape
        if len(shape) != 2:
            raise ValueError(f"terrain must be 2-D, actual shape: {shape}")
        for name in ("ground_m", "top_m", "object_id"):
            if getattr(self, name).shape != shape:
                raise ValueError(
                    f"{name} must have the terrain's shape {shape}, actual: {getattr(self, name).shape}"
                )
        if not self.cell_m > 0:
            raise ValueError(f"cell_m must be > 0, actual value: {self.cell_m}")
        for index, obj in enumerate(self.objects):
            if obj.part_of != -1 and not (0 <= obj.part_of < len(self.objects) and obj.part_of != index):
                raise ValueError(
                    f"object {obj.name!r}: part_of must be -1 or the index of another object, "
                    f"actual value: {obj.part_of}"
                )

    @property
    def shape(self) -> tuple[int, int]:
        return self.terrain.shape

    @property
    def size_m(self) -> tuple[float, float]:
        """(width east-west, height north-south) in metres."""
        return (self.shape[1] * self.cell_m, self.shape[0] * self.cell_m)

    def cell_of(self, xy_m: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """(rows, cols) of world points (..., 2); may fall outside the grid (see ``inside``)."""
        xy = np.asarray(xy_m, dtype=np.float64)
        cols = np.floor((xy[..., 0] - self.origin_m[0]) / self.cell_m).astype(np.int64)
        rows = np.floor((xy[..., 1] - self.origin_m[1]) / self.cell_m).astype(np.int64)
        return rows, cols

    def inside(self, xy_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        rows, cols = self.cell_of(xy_m)
        return (rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1])

    def terrain_at(self, xy_m: NDArray[np.float64]) -> NDArray[np.uint8]:
        """Terrain class at world points (outside the grid: WATER, i.e. never enterable)."""
        rows, cols = self.cell_of(xy_m)
        inside = self.inside(xy_m)
        out = np.full(np.shape(rows), Terrain.WATER, dtype=np.uint8)
        out[inside] = self.terrain[rows[inside], cols[inside]]
        return out

    def cell_of_point(self, x_m: float, y_m: float) -> tuple[int, int]:
        """(row, col) of one world point: ``cell_of`` in scalar arithmetic (the same floats), for the
        per-tick lookups of the robot (numpy costs microseconds per call on a single point)."""
        return (
            math.floor((y_m - self.origin_m[1]) / self.cell_m),
            math.floor((x_m - self.origin_m[0]) / self.cell_m),
        )

    def terrain_at_point(self, x_m: float, y_m: float) -> int:
        """``terrain_at`` of one point, as an int (outside the grid: WATER)."""
        row, col = self.cell_of_point(x_m, y_m)
        if 0 <= row < self.terrain.shape[0] and 0 <= col < self.terrain.shape[1]:
            return int(self.terrain[row, col])
        return int(Terrain.WATER)

    def ground_at_point(self, x_m: float, y_m: float) -> float:
        """``ground_at`` of one point, as a float (outside the grid: 0)."""
        row, col = self.cell_of_point(x_m, y_m)
        if 0 <= row < self.ground_m.shape[0] and 0 <= col < self.ground_m.shape[1]:
            return float(self.ground_m[row, col])
        return 0.0

    def ground_at(self, xy_m: NDArray[np.float64]) -> NDArray[np.float32]:
        rows, cols = self.cell_of(xy_m)
        inside = self.inside(xy_m)
        out = np.zeros(np.shape(rows), dtype=np.float32)
        out[inside] = self.ground_m[rows[inside], cols[inside]]
        return out

    def cell_center(self, rows: NDArray[np.int64], cols: NDArray[np.int64]) -> NDArray[np.float64]:
        """World (x, y) of cell centres."""
        x = self.origin_m[0] + (np.asarray(cols) + 0.5) * self.cell_m
        y = self.origin_m[1] + (np.asarray(rows) + 0.5) * self.cell_m
        return np.stack([x, y], axis=-1)

    def object_named(self, name: str) -> int:
        """Index of the object with this name; ValueError naming the known ones otherwise."""
        for index, obj in enumerate(self.objects):
            if obj.name == name:
                return index
        raise ValueError(f"no object named {name!r}; known: {[o.name for o in self.objects]}")

    @property
    def pois(self) -> list[int]:
        """Indices of the points of interest (episode goals), in scene order."""
        return [i for i, obj in enumerate(self.objects) if obj.kind == "poi"]

    # -- persistence --------------------------------------------------------------------------

    def save(self, path: str | Path) -> Path:
        """Write an uncompressed .npz (fast to load: ~0.1 s for 3000 x 3000 cells); the object table
        goes in as JSON text, so loading never unpickles anything."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        objects = json.dumps([asdict(o) for o in self.objects])
        np.savez(
            path,
            name=self.name,
            seed=self.seed,
            cell_m=self.cell_m,
            origin_m=np.asarray(self.origin_m),
            terrain=self.terrain,
            ground_m=self.ground_m,
            top_m=self.top_m,
            object_id=self.object_id,
            objects_json=np.array(objects),
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> World:
        with np.load(Path(path), allow_pickle=False) as data:
            objects = [
                WorldObject(
                    name=o["name"],
                    kind=o["kind"],
                    position_m=tuple(o["position_m"]),
                    colour=tuple(o["colour"]),
                    words=tuple(o["words"]),
                    part_of=int(o.get("part_of", -1)),
                )
                for o in json.loads(str(data["objects_json"]))
            ]
            return cls(
                name=str(data["name"]),
                seed=int(data["seed"]),
                cell_m=float(data["cell_m"]),
                origin_m=(float(data["origin_m"][0]), float(data["origin_m"][1])),
                terrain=data["terrain"],
                ground_m=data["ground_m"],
                top_m=data["top_m"],
                object_id=data["object_id"],
                objects=objects,
            )
