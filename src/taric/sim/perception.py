"""Sim-grounded perception: TARIC's ``Perception`` from the simulator's rendered labels (paper Sec. III-A).

The offline stand-in for the VLM. It reads the frame the simulator attaches to every observation,
``obs.extras["frame"]`` (duck-typed: ``depth_m`` (H, W) z-depth in metres, +inf for sky;
``terrain`` (H, W) uint8 ``Terrain`` class, 255 for sky; ``object_id`` (H, W) index into
``world.objects``, -1 for none), and answers the navigator's three questions from ground truth
through a documented noise model. All randomness comes from the ``rng`` given to the constructor,
drawn in a fixed order per call: the same seed, frames and calls give the same scores. The symbols
below are the fields of ``SimPerceptionConfig``.

**Instruction.** "<verb> ... to the <goal>. <route description>" is split by
``taric.perception.vlm.split_instruction``; an instruction without "to (the)" is tried as
"<find | reach | locate | visit | approach | toward(s)> the <goal>. <route>". A goal phrase is cut
at a spatial preposition ("library near the lake" -> "library"; the cut part leads the route).
Words are lower-cased, singularised and stripped of stop words. The goal phrase is matched to the
world object sharing most words with it (its name and ``words``; ties: higher Jaccard overlap, then
a POI, then the lower index); a match needs a shared word that is not a colour. No match: the
phrase names no known object and its goal scores are distractor-like noise only. The exploration
phrase names (a) the objects whose ``words`` (name if none) it covers by at least
``landmark_min_overlap``, again with a non-colour word, and (b) the terrain classes of its terrain
words ("path" -> DIRT, PAVED; "road" -> PAVED; "lawn", "grass" -> GRASS; "woods", "forest" -> TREE;
"lake", "river", "water" -> WATER; "bridge" -> BRIDGE; see ``TERRAIN_WORDS``).

**Goal tiles** (phrase = the goal phrase). With n_j the pixels of object j in tile i and
eps_ij ~ N(0, ``size_log_std``) a misjudged apparent size,

    e_ij = [u_ij >= exp(-n_j / n_miss)] * a_j * s_max * (1 - exp(-n_j * exp(eps_ij) / n0)),

s_max = ``goal_max_score``, n0 = ``goal_saturation_px``, u_ij ~ U(0, 1), n_miss = ``miss_scale_px``
(0 disables misses): the response saturates after a few pixels, and a tiny distant goal gives a
weak peak that is often missed altogether (1 px: missed 72 % of the time, 10 px: 4 %), so its
evidence is intermittent, as a VLM's is.
a_goal = 1; any other object is a distractor with
a_j = a0_j / (1 + N_j exp(eps_ij) / n_res), N_j the object's pixels in the whole frame,
a0_j = min(``distractor_max``, w_word * |T_j & T_g| / |T_g| + w_colour * max(0, 1 - |c_j - c_g| / r)),
T the word sets (T_g: the phrase's and the goal object's words), c the RGB colours, r =
``colour_radius``, w = ``distractor_word_weight``, ``distractor_colour_weight``, n_res =
``distractor_resolve_px``. The confusion falls with the distractor's apparent size: a brown blob of
a few pixels reads like the "wooden pavilion" asked for, a wooden bench filling a tile is plainly a
bench (a VLM sees an object's category only once it spans a few of its image tokens; Qwen2.5-VL
merges 28 x 28 px into one token at 640 x 480). Without this, a distractor beside the path kept
passing the gate from any distance, up to the moment the robot reached it. The size that resolves
the category is the object's in the whole frame, not in the tile: the model sees the whole bench,
so a tile holding only the edge of a bench 5 m away is not read as the pavilion (with the count
per tile, such edge tiles kept the gate open and the robot parked at the bench). Objects combine by
a noisy OR, e_i = 1 - prod_j (1 - e_ij), and the score is s_i = clip(e_i + b_i, 0, 1) with
background b_i ~ N(``background_mean``, ``background_std``).

**Exploration tiles** (phrase = the exploration phrase). A pixel p counts, m_p = 1, when it shows
a named landmark object or a named terrain class; far pixels weigh more (a direction cue, not a
floor cue), w(d) = min(1, d / ``far_depth_m``) ** ``far_weight_power``: a strip of ground covers
pixels in proportion to 1 / d^3 per metre of depth, so the default power 3 makes a path count by its
length in view (up to ``far_depth_m``), not by how close it is. Over the A_i pixels of tile i,

    f_i = sum_p m_p w(d_p) / A_i,   e_i = s_max_e * (1 - exp(-f_i * exp(eps_i) / f0)),

s_max_e = ``exploration_max_score``, f0 = ``exploration_saturation``, eps_i ~ N(0, ``size_log_std``),
plus the same background b_i. A phrase that is neither (or both, when the instruction did not split)
gets the noisy OR of the goal and exploration responses.

**Sectors.** Sector i spans the pixel columns of ``sector_columns_px`` (index 0 leftmost) over the
lower ``near_field_fraction`` of the image; its near field is the non-sky pixels there with depth
in [``near_min_m``, ``near_max_m``]. Fewer than ``min_near_share`` of the region's pixels (looking
over a drop, at the sky, or at a wall closer than ``near_min_m``): s_i = 0 (unknown = not
traversable). Otherwise, with t_p = ``TERRAIN[class].traversability`` of the near-field pixels,

    s_i = clip((1 - alpha) mean(t) + alpha quantile_q(t) + sigma_i z_i, 0, 1),   z_i ~ N(0, 1),
    sigma_i = sigma_0 + sigma_mix * H_i + sigma_curb * g_i,

alpha = ``quantile_weight``, q = ``low_quantile`` (an obstacle or water on more than a share q of
the near field pulls the score towards its traversability), sigma_0 = ``sector_std``, sigma_mix =
``mixed_std``, sigma_curb = ``curb_std``. H_i = (ground share) * (1 - sum_c p_c^2) is the class
impurity among ground classes (grass next to pavement; solid obstacles and water are unambiguous).
g_i = min(1, curb share / ``curb_share_ref``) * min(1, depth span of the curb pixels / near band)
is high for a curb seen at a glancing angle (running away from the camera). A barrier, a class
less traversable than ``barrier_traversability`` on at least ``barrier_share`` of the near field
(a curb line, a trunk, the shore), caps the score at its traversability + ``barrier_margin``,
before and after the noise: driving through the sector means crossing it, however thin it looks,
and the noise of an ambiguous sector never lifts it through a barrier. A VLM is unsure about a curb
(the paper's failure mode 3 is *over-conservative* grounding there), not blind to it; with noise
that could lift a curbed sector past the wheeled threshold (a single score of 0.78 at sigma 0.2
over a 0.5 cap), robots started beside a curb drove into it within seconds.

**Implementation** (exact, nothing above is approximated; the draws are those of a per-pixel
implementation, in the same order). The three calls of a navigator step share one frame, so
per-frame work is done once and cached by the frame's identity (the frame object and its three
arrays: a frame must not be changed in place between calls; the renderer returns fresh arrays per
frame). The edges of a set of boxes cut the image into a grid of cells; numba kernels (compiled once,
cached on disk) count each present object's pixels and sum m_p w(d_p) per cell, and a summed-area
table of the cells gives every box's sum (integer, so exact, for the pixel counts n_ij). The sector
kernel counts the near-field pixels of each class per sector: the mean, H_i and quantile_q(t) follow
from these class counts, the quantile as ``np.quantile``'s linear interpolation between the same two
order statistics, read off the cumulative counts in order of traversability.
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from taric.perception.base import Perception
from taric.perception.vlm import split_instruction
from taric.sim.world import TERRAIN, Terrain, World
from taric.traversability import sector_columns_px
from taric.types import Observation, Phrases

__all__ = ["SKY", "TERRAIN_WORDS", "SimPerception", "SimPerceptionConfig", "split_goal_route"]

SKY = 255
"""``Frame.terrain`` value of sky pixels."""

#: Terrain words of an exploration phrase (singular, lower case) and the classes they name.
TERRAIN_WORDS: dict[str, tuple[Terrain, ...]] = {
    **dict.fromkeys(("path", "footpath", "walkway"), (Terrain.DIRT, Terrain.PAVED)),
    **dict.fromkeys(("trail", "track", "dirt", "gravel"), (Terrain.DIRT,)),
    **dict.fromkeys(("road", "street", "sidewalk", "pavement", "paved", "asphalt"), (Terrain.PAVED,)),
    **dict.fromkeys(("lawn", "grass", "field", "meadow", "grassland"), (Terrain.GRASS,)),
    **dict.fromkeys(("wood", "forest", "tree", "woodland"), (Terrain.TREE,)),
    **dict.fromkeys(("lake", "river", "water", "pond", "stream", "creek"), (Terrain.WATER,)),
    "bridge": (Terrain.BRIDGE,),
    **dict.fromkeys(("rock", "rocky", "rough", "boulder"), (Terrain.ROUGH,)),
    **dict.fromkeys(("bush", "hedge", "shrub"), (Terrain.BUSH,)),
    **dict.fromkeys(("curb", "kerb"), (Terrain.CURB,)),
}


def _word_set(text: str) -> frozenset[str]:
    return frozenset(text.split())


_COLOUR_WORDS = _word_set(
    "red green blue yellow orange purple violet white black grey gray brown pink golden gold "
    "silver beige tan dark light bright"
)
_STOP_WORDS = _word_set(
    "a an the this that these those to of and or then at in on into onto from with without along "
    "past by for near up down over under through toward towards around between across behind "
    "beside beyond via until while after before it its you your please go walk head follow "
    "continue keep take turn move drive left right straight ahead reach find locate visit "
    "approach deliver bring get arrive stay staying is are be which where when there here"
)
_GROUND = np.zeros(256, dtype=bool)
_GROUND[[Terrain.PAVED, Terrain.DIRT, Terrain.GRASS, Terrain.ROUGH, Terrain.CURB, Terrain.BRIDGE]] = True
_TRAVERSABILITY = np.zeros(256, dtype=np.float64)
for _terrain, _info in TERRAIN.items():
    _TRAVERSABILITY[_terrain] = _info.traversability
_BY_TRAVERSABILITY = np.argsort(_TRAVERSABILITY, kind="stable")
"""(256,) terrain values in ascending order of traversability (other values: 0, as water)."""
_SORTED_TRAVERSABILITY = _TRAVERSABILITY[_BY_TRAVERSABILITY]
_CURB = int(Terrain.CURB)
_CELLS_CACHE_SIZE = 256
"""Box layouts whose cell grids a ``SimPerception`` keeps."""

_TOKEN = re.compile(r"[a-z0-9]+")
_GOAL_VERB = re.compile(
    r"\b(?:find|reach|locate|visit|approach|towards?)\s+(?:the |a |an )?(?P<goal>[^.,;:!?]+)[.,;:!?]?"
    r"\s*(?P<route>.*)",
    re.IGNORECASE | re.DOTALL,
)
_GOAL_CUT = re.compile(
    r"\s+(?:across|near|behind|beside|beyond|past|next to|by the|on the other side of|opposite)\b",
    re.IGNORECASE,
)


@dataclass(frozen=True, kw_only=True)
class SimPerceptionConfig:
    """The noise model of ``SimPerception`` (module docstring); scores are unitless in [0, 1]."""

    # -- goal tiles --
    goal_max_score: float = 0.9
    """s_max: response of a tile the goal fills."""
    goal_saturation_px: float = 6.0
    """n0, pixels: the goal's response reaches 63 % of s_max at this many visible pixels in a tile."""
    miss_scale_px: float = 3.0
    """n_miss, pixels: an object with n pixels in a tile is missed there with probability exp(-n / n_miss)."""
    size_log_std: float = 0.5
    """Std of the log-normal factor on the apparent size (pixels or weighted fraction) of a response."""
    background_mean: float = 0.05
    """Mean of the per-tile background score."""
    background_std: float = 0.03
    """Std of the per-tile background score."""
    distractor_word_weight: float = 0.5
    """Distractor factor per unit share of the goal's words an object carries."""
    distractor_colour_weight: float = 0.25
    """Distractor factor of an object with exactly the goal's colour."""
    distractor_max: float = 0.6
    """Cap of a distractor's factor a0_j (the goal's is 1)."""
    distractor_resolve_px: float = 200.0
    """n_res, pixels: a distractor's confusion a_j halves at this apparent size in a tile (a 14 x 14
    px blob, a quarter of one 28 x 28 px Qwen2.5-VL token); ``math.inf`` keeps it constant."""
    colour_radius: float = 60.0
    """RGB distance (0-255 units) at which colour similarity falls to 0."""
    # -- exploration tiles --
    exploration_max_score: float = 0.9
    """s_max_e: response of a tile full of far named terrain or landmarks."""
    exploration_saturation: float = 0.002
    """f0: depth-weighted named-pixel fraction at which the response reaches 63 % of s_max_e."""
    far_depth_m: float = 40.0
    """Depth from which a pixel has full weight, m."""
    far_weight_power: float = 3.0
    """Exponent of the depth weight w(d) = min(1, d / far_depth_m) ** power."""
    landmark_min_overlap: float = 0.5
    """Share of an object's words the exploration phrase must contain to name it."""
    # -- sectors --
    barrier_share: float = 0.02
    """A class below ``barrier_traversability`` on at least this share of a sector's near field is a
    barrier the sector cannot be driven through without crossing (a curb line, a trunk, a shore)."""
    barrier_traversability: float = 0.5
    """Classes less traversable than this can be barriers."""
    barrier_margin: float = 0.2
    """A barrier caps the sector's score at its traversability plus this (a curb, 0.3, caps at 0.5:
    out for the wheeled robot's 0.7, borderline for the legged robot's 0.5)."""
    near_min_m: float = 0.5
    """Near edge of the near-field depth band, m: from the closest ground a forward camera sees (about
    1 m for a camera 0.8 m up with a 90 deg field of view), so that a curb or a trunk right beside the
    robot still blocks its sector."""
    near_max_m: float = 12.0
    """Far edge, m. Far enough to stay predictive: the navigator applies a result 2.8 s after its
    capture and the next one arrives 2.8 s later, so the robot is 2-5 m past the capture pose before
    it acts on it (paper failure mode 4: the reactive horizon is bounded by the VLM refresh)."""
    near_field_fraction: float = 0.5
    """Sectors look at this lower fraction of the image (as ``VLMConfig.near_field_fraction``)."""
    min_near_share: float = 0.05
    """A sector with fewer near-field pixels than this share of its region scores 0 (unknown)."""
    low_quantile: float = 0.1
    """q of the low quantile blended in: obstacles above this share of the near field dominate."""
    quantile_weight: float = 0.5
    """alpha: weight of the low quantile against the mean."""
    sector_std: float = 0.03
    """sigma_0: noise std on any sector."""
    mixed_std: float = 0.2
    """sigma_mix: extra std per unit class impurity of the ground (grass next to pavement)."""
    curb_std: float = 0.15
    """sigma_curb: extra std of a curb seen at a glancing angle."""
    curb_share_ref: float = 0.05
    """Curb share of the near field from which a curb counts fully in g_i."""

    def __post_init__(self) -> None:
        positive = (
            "goal_saturation_px",
            "colour_radius",
            "exploration_saturation",
            "far_depth_m",
            "distractor_resolve_px",
        )
        for name in positive:
            _require(getattr(self, name) > 0.0, f"{name} must be > 0, actual value: {getattr(self, name)}")
        unit = (
            "goal_max_score",
            "exploration_max_score",
            "distractor_max",
            "background_mean",
            "landmark_min_overlap",
            "low_quantile",
            "quantile_weight",
            "min_near_share",
        )
        for name in unit:
            value = getattr(self, name)
            _require(0.0 <= value <= 1.0, f"{name} must be in [0, 1], actual value: {value}")
        non_negative = (
            "miss_scale_px",
            "size_log_std",
            "background_std",
            "distractor_word_weight",
            "distractor_colour_weight",
            "far_weight_power",
            "sector_std",
            "mixed_std",
            "curb_std",
        )
        for name in non_negative:
            value = getattr(self, name)
            _require(value >= 0.0, f"{name} must be >= 0, actual value: {value}")
        _require(
            self.curb_share_ref > 0.0, f"curb_share_ref must be > 0, actual value: {self.curb_share_ref}"
        )
        _require(
            0.0 <= self.near_min_m < self.near_max_m,
            "near band must satisfy 0 <= near_min_m < near_max_m, "
            f"actual values: {self.near_min_m}, {self.near_max_m}",
        )
        _require(
            0.0 < self.near_field_fraction <= 1.0,
            f"near_field_fraction must be in (0, 1], actual value: {self.near_field_fraction}",
        )


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


# -- words ------------------------------------------------------------------------------------------


def _singular(word: str) -> str:
    if len(word) > 4 and word.endswith("ies"):
        return word[:-3] + "y"
    if len(word) > 4 and word.endswith(("shes", "ches", "xes", "sses")):
        return word[:-2]
    if len(word) > 3 and word.endswith("s") and not word.endswith(("ss", "us", "is")):
        return word[:-1]
    return word


def _tokens(text: str | Iterable[str]) -> frozenset[str]:
    """Content words of a text (or of several): lower case, singular, no stop words."""
    joined = text if isinstance(text, str) else " ".join(text)
    return frozenset(_singular(w) for w in _TOKEN.findall(joined.lower()) if w not in _STOP_WORDS)


def _names(shared: frozenset[str]) -> bool:
    """A match needs a shared word that is not a colour."""
    return bool(shared - _COLOUR_WORDS)


def split_goal_route(instruction: str) -> Phrases:
    """Goal and route phrases of "<verb> ... to the <goal>. <route>" or "find the <goal>. <route>"."""
    text = " ".join(instruction.split())
    phrases = split_instruction(text)
    if phrases.goal == text:  # no "to (the) <goal>"
        match = _GOAL_VERB.search(text)
        if match is None or not match["goal"].strip():
            return phrases  # the whole instruction is both phrases
        goal, route = match["goal"].strip(), match["route"].strip()
        phrases = Phrases(goal=goal, exploration=route or goal)
    cut = _GOAL_CUT.search(phrases.goal)
    if cut is not None and cut.start() > 0:
        goal, rest = phrases.goal[: cut.start()].strip(), phrases.goal[cut.start() :].strip()
        route = phrases.exploration if phrases.exploration != phrases.goal else ""
        phrases = Phrases(goal=goal, exploration=f"{rest}, {route}" if route else rest)
    return phrases


# -- the phrase models ------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True, eq=False)
class _PhraseModel:
    goal_index: int | None
    gain: NDArray[np.float64]
    """(n_objects,) a_j of the goal response."""
    landmark: NDArray[np.bool_]
    """(n_objects + 1,) named objects, shifted by one (index 0 = no object)."""
    terrain: NDArray[np.bool_]
    """(256,) named terrain classes."""
    use_goal: bool
    use_exploration: bool


class SimPerception(Perception):
    """``Perception`` from the simulator's frame (``obs.extras["frame"]``) with seeded noise.

    Keeps the data of the last frame it scored (see Implementation in the module docstring): change a
    frame's arrays in place between calls and the scores are of the old content.
    """

    reads_rgb = False
    """Scores come from the frame's depth and labels only (``Perception.reads_rgb``)."""

    def __init__(
        self, world: World, rng: np.random.Generator, config: SimPerceptionConfig | None = None
    ) -> None:
        if not isinstance(world, World):
            raise TypeError(f"world must be a World, actual type: {type(world).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy Generator, actual type: {type(rng).__name__}")
        self.world = world
        self.rng = rng
        self.config = config if config is not None else SimPerceptionConfig()
        self._object_tokens = [_tokens((o.name, *o.words)) for o in world.objects]
        self._object_words = [_tokens(o.words) or _tokens(o.name) for o in world.objects]
        self._colours = np.array([o.colour for o in world.objects], dtype=np.float64).reshape(-1, 3)
        self.phrases: Phrases | None = None
        self._models: dict[str, _PhraseModel] = {}
        self._frame_cache: _FrameData | None = None
        self._cells_cache: dict[tuple[int, int, bytes], _Cells] = {}

    # -- instruction -----------------------------------------------------------------------------

    def parse_instruction(self, instruction: str) -> Phrases:
        if not isinstance(instruction, str) or not instruction.strip():
            raise ValueError(f"instruction must be a non-empty str, actual value: {instruction!r}")
        self.phrases = split_goal_route(instruction)
        self._models = {}
        return self.phrases

    def match_object(self, phrase: str) -> int | None:
        """Index of the object the phrase names best (normally a POI), None if it names none."""
        words = _tokens(phrase)
        best, best_key = None, (0, 0.0, False)
        for index, (obj, obj_words) in enumerate(zip(self.world.objects, self._object_tokens, strict=True)):
            shared = words & obj_words
            if not _names(shared):
                continue
            key = (len(shared), len(shared) / len(words | obj_words), obj.kind == "poi")
            if key > best_key:
                best, best_key = index, key
        return best

    def named_landmarks(self, phrase: str) -> tuple[int, ...]:
        """Indices of the objects an exploration phrase names by their words."""
        words = _tokens(phrase)
        return tuple(
            index
            for index, obj_words in enumerate(self._object_words)
            if obj_words
            and _names(words & obj_words)
            and len(words & obj_words) / len(obj_words) >= self.config.landmark_min_overlap
        )

    @staticmethod
    def named_terrain(phrase: str) -> tuple[Terrain, ...]:
        """Terrain classes an exploration phrase names, in ``Terrain`` order."""
        words = _tokens(phrase)
        named = {t for word in words for t in TERRAIN_WORDS.get(word, ())}
        return tuple(sorted(named))

    def _model(self, phrase: str) -> _PhraseModel:
        model = self._models.get(phrase)
        if model is None:
            is_goal = self.phrases is not None and phrase == self.phrases.goal
            is_exploration = self.phrases is not None and phrase == self.phrases.exploration
            both = is_goal == is_exploration  # an unsplit instruction, or a phrase never parsed
            model = self._build_model(
                phrase, use_goal=is_goal or both, use_exploration=is_exploration or both
            )
            self._models[phrase] = model
        return model

    def _build_model(self, phrase: str, *, use_goal: bool, use_exploration: bool) -> _PhraseModel:
        cfg = self.config
        goal = self.match_object(phrase)
        reference = _tokens(phrase) | (self._object_tokens[goal] if goal is not None else frozenset())
        n_objects = len(self.world.objects)
        word_share = np.array(
            [len(reference & t) / max(1, len(reference)) for t in self._object_tokens], dtype=np.float64
        ).reshape(n_objects)
        colour = np.zeros(n_objects)
        if goal is not None:
            distance = np.linalg.norm(self._colours - self._colours[goal], axis=1)
            colour = np.maximum(0.0, 1.0 - distance / cfg.colour_radius)
        gain = np.minimum(
            cfg.distractor_max,
            cfg.distractor_word_weight * word_share + cfg.distractor_colour_weight * colour,
        )
        if goal is not None:
            gain[goal] = 1.0
        landmark = np.zeros(n_objects + 1, dtype=bool)
        landmark[np.asarray(self.named_landmarks(phrase), dtype=np.int64) + 1] = True
        terrain = np.zeros(256, dtype=bool)
        terrain[list(self.named_terrain(phrase))] = True
        return _PhraseModel(
            goal_index=goal,
            gain=gain,
            landmark=landmark,
            terrain=terrain,
            use_goal=use_goal,
            use_exploration=use_exploration,
        )

    def goal_object(self) -> int | None:
        """Index of the object the parsed goal phrase names, None before parsing or if none."""
        return None if self.phrases is None else self._model(self.phrases.goal).goal_index

    # -- tiles -----------------------------------------------------------------------------------

    def score_tiles(
        self, obs: Observation, boxes_px: NDArray[np.float64], phrase: str
    ) -> NDArray[np.float64]:
        if not isinstance(phrase, str) or not phrase.strip():
            raise ValueError(f"phrase must be a non-empty str, actual value: {phrase!r}")
        frame = self._frame(obs)
        bounds = _pixel_bounds(boxes_px, obs.camera.width, obs.camera.height)
        cells = self._cells(bounds, obs.camera.width, obs.camera.height)
        model = self._model(phrase)
        evidence = np.zeros(len(bounds))
        if model.use_goal:
            evidence = self._goal_evidence(frame, cells, model)
        if model.use_exploration:
            exploration = self._exploration_evidence(frame, bounds, cells, model)
            evidence = 1.0 - (1.0 - evidence) * (1.0 - exploration)
        background = self.rng.normal(self.config.background_mean, self.config.background_std, len(bounds))
        return np.clip(np.nan_to_num(evidence + background), 0.0, 1.0)

    def _goal_evidence(self, frame: _FrameData, cells: _Cells, model: _PhraseModel) -> NDArray[np.float64]:
        """Noisy OR over the objects of e_ij = seen_ij a_j s_max (1 - exp(-n_ij exp(eps_ij) / n0)),
        a_j of a distractor falling with its apparent size (module docstring)."""
        cfg = self.config
        n_boxes = len(cells.corners)
        relevant = np.flatnonzero(frame.present & (model.gain > 0.0))
        if relevant.size == 0 or n_boxes == 0:
            return np.zeros(n_boxes)
        cell_counts = _object_cell_counts(
            frame.pixel_order,
            frame.pixel_start,
            relevant,
            frame.width,
            cells.row_cell,
            cells.col_cell,
            cells.shape,
        )
        counts = cells.box_sums(cell_counts).astype(np.float64)  # (k, N): n_ij, exact integer sums
        seen = self.rng.random(counts.shape) >= np.exp(-counts / max(cfg.miss_scale_px, 1e-12))
        size_noise = self.rng.normal(0.0, cfg.size_log_std, counts.shape)
        size = counts * np.exp(size_noise)
        # distractors resolve with their size in the whole frame (the model sees the whole object,
        # not one tile of it); the goal keeps a = 1
        gain = model.gain[relevant, None]
        whole = np.diff(frame.pixel_start)[relevant, None] * np.exp(size_noise)
        distractor = relevant[:, None] != (-1 if model.goal_index is None else model.goal_index)
        gain = np.where(distractor, gain / (1.0 + whole / cfg.distractor_resolve_px), gain)
        strength = seen * gain * cfg.goal_max_score
        response = strength * -np.expm1(-size / cfg.goal_saturation_px)
        return 1.0 - np.prod(1.0 - response, axis=0)

    def _exploration_evidence(
        self, frame: _FrameData, bounds: NDArray[np.int64], cells: _Cells, model: _PhraseModel
    ) -> NDArray[np.float64]:
        """e_i = s_max_e (1 - exp(-f_i exp(eps_i) / f0)), f_i the depth-weighted named-pixel share."""
        cfg = self.config
        cell_sums = _named_weight_cells(
            frame.depth_m,
            frame.terrain,
            frame.object_id,
            model.terrain,
            model.landmark,
            cfg.far_depth_m,
            cfg.far_weight_power,
            cells.row_cell,
            cells.col_cell,
            cells.shape,
        )
        sums = np.maximum(cells.box_sums(cell_sums[None])[0], 0.0)  # table differences may round below 0
        area = (bounds[:, 2] - bounds[:, 0]) * (bounds[:, 3] - bounds[:, 1])
        share = np.divide(sums, area, out=np.zeros(len(bounds)), where=area > 0)
        share = share * np.exp(self.rng.normal(0.0, cfg.size_log_std, len(bounds)))
        return cfg.exploration_max_score * -np.expm1(-share / cfg.exploration_saturation)

    # -- sectors ---------------------------------------------------------------------------------

    def score_sectors(self, obs: Observation, n_sectors: int) -> NDArray[np.float64]:
        if isinstance(n_sectors, bool) or not isinstance(n_sectors, (int, np.integer)) or n_sectors < 1:
            raise ValueError(f"n_sectors must be a positive int, actual value: {n_sectors!r}")
        frame = self._frame(obs)
        cfg = self.config
        top = max(0, math.ceil(obs.camera.height * (1.0 - cfg.near_field_fraction) - 0.5))
        columns = np.clip(np.ceil(sector_columns_px(obs.camera, n_sectors) - 0.5), 0, obs.camera.width)
        columns = columns.astype(np.int64).reshape(n_sectors, 2)
        counts, curb_min_m, curb_max_m = _sector_counts(
            frame.depth_m, frame.terrain, top, columns, cfg.near_min_m, cfg.near_max_m
        )
        region = (obs.camera.height - top) * np.maximum(0, columns[:, 1] - columns[:, 0])
        known = counts.sum(axis=1) >= np.maximum(1.0, cfg.min_near_share * region)
        curb_span_m = np.where(counts[:, _CURB] > 0, curb_max_m - curb_min_m, 0.0)
        base, std, cap = self._sector_statistics(counts, curb_span_m)
        noise = self.rng.standard_normal(n_sectors)
        return np.where(known, np.clip(np.minimum(base + std * noise, cap), 0.0, 1.0), 0.0)

    def _sector_statistics(
        self, counts: NDArray[np.int64], curb_span_m: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(capped mean-quantile blend, noise std sigma_i, barrier cap or +inf) of each sector from
        its near-field class counts (S, 256) and the depth span of its curb pixels; meaningless
        where a sector has no pixels."""
        cfg = self.config
        n = np.maximum(counts.sum(axis=1), 1)
        mean = counts @ _TRAVERSABILITY / n
        blend = (1.0 - cfg.quantile_weight) * mean + cfg.quantile_weight * _class_quantile(
            counts, n, cfg.low_quantile
        )
        ground_counts = counts[:, _GROUND]
        n_ground = ground_counts.sum(axis=1)
        shares = ground_counts / np.maximum(n_ground, 1)[:, None]
        impurity = np.where(n_ground > 0, n_ground / n * (1.0 - np.sum(shares**2, axis=1)), 0.0)
        n_curb = counts[:, _CURB]
        span = curb_span_m / (cfg.near_max_m - cfg.near_min_m)
        glance = np.fmin(1.0, n_curb / n / cfg.curb_share_ref) * np.fmin(1.0, span)  # fmin(1, nan) = 1
        sigma = cfg.sector_std + cfg.mixed_std * impurity + cfg.curb_std * glance
        present = counts / n[:, None] >= cfg.barrier_share
        barrier = np.where(present & (cfg.barrier_traversability > _TRAVERSABILITY), _TRAVERSABILITY, np.inf)
        cap = barrier.min(axis=1) + cfg.barrier_margin
        return np.minimum(blend, cap), sigma, cap

    # -- frame plumbing --------------------------------------------------------------------------

    def _cells(self, bounds: NDArray[np.int64], width: int, height: int) -> _Cells:
        """``_Cells.of`` memoised by the boxes' pixel bounds: the exploration grid is the same every
        step and the goal pyramid is laid over a few recurring regions (read-only, so shared)."""
        key = (width, height, bounds.tobytes())
        cells = self._cells_cache.get(key)
        if cells is None:
            if len(self._cells_cache) >= _CELLS_CACHE_SIZE:
                self._cells_cache.pop(next(iter(self._cells_cache)))  # the oldest entry
            cells = self._cells_cache[key] = _Cells.of(bounds, width, height)
        return cells

    def _frame(self, obs: Observation) -> _FrameData:
        """The per-frame data of ``obs.extras["frame"]``, built once per frame and cached."""
        frame, arrays = _frame_arrays(obs)
        cached = self._frame_cache
        if cached is not None and cached.source is frame and all(map(operator.is_, cached.arrays, arrays)):
            return cached
        self._frame_cache = _FrameData.build(frame, arrays, len(self.world.objects))
        return self._frame_cache


def _class_quantile(counts: NDArray[np.int64], n: NDArray[np.int64], q: float) -> NDArray[np.float64]:
    """``np.quantile(t, q)`` (method "linear") of the traversabilities t of each row's pixels, from
    their class counts (S, 256): exact, the same arithmetic on the same two order statistics."""
    cumulative = np.cumsum(counts[:, _BY_TRAVERSABILITY], axis=1)  # pixels up to each class, sorted by t
    position = (n - 1) * q
    top = position >= n - 1
    lower = np.where(top, n - 1, np.floor(position)).astype(np.int64)
    upper = np.minimum(lower + 1, n - 1)
    last = len(_SORTED_TRAVERSABILITY) - 1  # reached only by a row without pixels
    a = _SORTED_TRAVERSABILITY[np.minimum(np.sum(cumulative <= lower[:, None], axis=1), last)]  # t_(lower)
    b = _SORTED_TRAVERSABILITY[np.minimum(np.sum(cumulative <= upper[:, None], axis=1), last)]
    gamma = np.where(top, 0.0, position - lower)
    return np.where(gamma >= 0.5, b - (b - a) * (1.0 - gamma), a + (b - a) * gamma)  # numpy's _lerp


# -- frame plumbing ---------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _FrameData:
    """One frame's arrays in kernel-ready dtypes and its object pixels grouped by object."""

    source: object
    """The frame: held, so that the identity the cache compares is not reused."""
    arrays: tuple[np.ndarray, ...]
    """(depth_m, terrain, object_id) as read from the frame."""
    depth_m: NDArray[np.floating]
    terrain: NDArray[np.uint8]
    object_id: NDArray[np.integer]
    width: int
    present: NDArray[np.bool_]
    """(n_objects,) objects with pixels in the frame."""
    pixel_start: NDArray[np.int64]
    """(n_objects + 1,) object j's pixels are ``pixel_order[pixel_start[j]:pixel_start[j + 1]]``."""
    pixel_order: NDArray[np.int64]
    """Flat indices of the pixels of the objects, grouped by object."""

    @classmethod
    def build(cls, source: object, arrays: tuple[np.ndarray, ...], n_objects: int) -> _FrameData:
        depth, terrain, object_id = arrays
        if depth.dtype not in (np.float32, np.float64):
            depth = depth.astype(np.float64)
        if object_id.dtype not in (np.int32, np.int64):
            object_id = object_id.astype(np.int64)
        object_id = np.ascontiguousarray(object_id)
        start, order = _group_object_pixels(object_id, n_objects)
        return cls(
            source=source,
            arrays=arrays,
            depth_m=np.ascontiguousarray(depth),
            terrain=np.ascontiguousarray(terrain.astype(np.uint8, copy=False)),
            object_id=object_id,
            width=object_id.shape[1],
            present=np.diff(start) > 0,
            pixel_start=start,
            pixel_order=order,
        )


def _frame_arrays(obs: Observation) -> tuple[object, tuple[np.ndarray, ...]]:
    """(frame, (depth_m, terrain, object_id)) of ``obs.extras["frame"]``, checked against the camera."""
    extras = obs.extras if isinstance(obs.extras, Mapping) else {}
    frame = extras.get("frame")
    if frame is None:
        raise ValueError(
            "SimPerception needs the simulator's frame in obs.extras['frame'] (with depth_m, terrain, "
            f"object_id), actual extras keys: {sorted(map(str, extras))}"
        )
    shape = (obs.camera.height, obs.camera.width)
    arrays = []
    for name in ("depth_m", "terrain", "object_id"):
        if not hasattr(frame, name):
            raise ValueError(f"obs.extras['frame'] has no attribute {name!r} (type {type(frame).__name__})")
        array = np.asarray(getattr(frame, name))
        if array.shape != shape:
            raise ValueError(
                f"frame.{name} must have shape {shape} to match the camera, actual: {array.shape}"
            )
        arrays.append(array)
    return frame, tuple(arrays)


def _pixel_bounds(boxes_px: NDArray[np.float64], width: int, height: int) -> NDArray[np.int64]:
    """Integer (u0, v0, u1, v1), end exclusive, of the pixels whose centres lie in each box."""
    try:
        boxes = np.asarray(boxes_px, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"boxes_px must be numeric (N, 4), actual value: {boxes_px!r}") from error
    if boxes.ndim != 2 or boxes.shape[1] != 4:
        raise ValueError(f"boxes_px must have shape (N, 4), actual shape: {boxes.shape}")
    if (
        not np.all(np.isfinite(boxes))
        or np.any(boxes[:, 2] < boxes[:, 0])
        or np.any(boxes[:, 3] < boxes[:, 1])
    ):
        raise ValueError(f"boxes_px must be finite (u0, v0, u1, v1) with u1 >= u0, v1 >= v0, actual: {boxes}")
    bounds = np.ceil(boxes - 0.5)
    bounds[:, [0, 2]] = np.clip(bounds[:, [0, 2]], 0, width)
    bounds[:, [1, 3]] = np.clip(bounds[:, [1, 3]], 0, height)
    return bounds.astype(np.int64)


@dataclass(frozen=True, eq=False)
class _Cells:
    """The grid of cells the edges of a set of boxes cut the image into: a box's sum of any per-pixel
    quantity is a sum over whole cells, read from a summed-area table of the cell sums."""

    row_cell: NDArray[np.int64]
    """(H,) cell row of each pixel row, -1 where no box reaches."""
    col_cell: NDArray[np.int64]
    """(W,) cell column of each pixel column, -1 where no box reaches."""
    corners: NDArray[np.int64]
    """(N, 4) edge indices (column u0, row v0, column u1, row v1) of each box."""
    shape: tuple[int, int]
    """(rows, columns) of cells."""

    @classmethod
    def of(cls, bounds: NDArray[np.int64], width: int, height: int) -> _Cells:
        u_edges, v_edges = np.unique(bounds[:, [0, 2]]), np.unique(bounds[:, [1, 3]])
        corners = np.stack(
            [np.searchsorted(u_edges if i % 2 == 0 else v_edges, bounds[:, i]) for i in range(4)], axis=1
        ).reshape(-1, 4)
        return cls(
            row_cell=_cell_index(v_edges, height),
            col_cell=_cell_index(u_edges, width),
            corners=corners,
            shape=(max(0, len(v_edges) - 1), max(0, len(u_edges) - 1)),
        )

    def box_sums(self, cell_sums: NDArray) -> NDArray:
        """(k, N) sums over each box of k per-cell quantities (k, rows, columns)."""
        table = np.zeros((cell_sums.shape[0], self.shape[0] + 1, self.shape[1] + 1), dtype=cell_sums.dtype)
        table[:, 1:, 1:] = cell_sums.cumsum(axis=1).cumsum(axis=2)
        u0, v0, u1, v1 = self.corners.T
        return table[:, v1, u1] - table[:, v0, u1] - table[:, v1, u0] + table[:, v0, u0]


def _cell_index(edges: NDArray[np.int64], size: int) -> NDArray[np.int64]:
    """Cell of each pixel index 0..size-1 between sorted edges, -1 before the first or from the last."""
    index = np.searchsorted(edges, np.arange(size), side="right") - 1
    index[index >= len(edges) - 1] = -1
    return index


# -- kernels ----------------------------------------------------------------------------------------
# Plain loops over the pixels, compiled by numba (cached on disk). Depth is read as the model sees it:
# NaN is +inf (nothing there), a negative depth is 0.


@numba.njit(cache=True)
def _group_object_pixels(object_id, n_objects):
    """(start (n_objects + 1,), order): flat indices of object j's pixels at order[start[j]:start[j + 1]];
    ids outside [0, n_objects) are no object."""
    height, width = object_id.shape
    start = np.zeros(n_objects + 1, dtype=np.int64)
    first = np.full(height, width)  # the object pixels of row v lie in columns first[v]..last[v]
    last = np.full(height, -1)
    for v in range(height):
        if object_id[v].max() < 0:  # a vectorised test skips the rows without objects (most of them)
            continue
        for u in range(width):
            o = object_id[v, u]
            if 0 <= o < n_objects:
                start[o + 1] += 1
                first[v] = min(first[v], u)
                last[v] = u
    start = np.cumsum(start)
    order = np.empty(start[-1], dtype=np.int64)
    fill = start[:-1].copy()
    for v in range(height):
        for u in range(first[v], last[v] + 1):
            o = object_id[v, u]
            if 0 <= o < n_objects:
                order[fill[o]] = v * width + u
                fill[o] += 1
    return start, order


@numba.njit(cache=True)
def _object_cell_counts(order, start, objects, width, row_cell, col_cell, shape):
    """(k, rows, columns) pixel counts of each of the k ``objects`` in each cell (``shape`` of the cells)."""
    counts = np.zeros((objects.size, shape[0], shape[1]), dtype=np.int64)
    for k in range(objects.size):
        j = objects[k]
        for i in range(start[j], start[j + 1]):
            r = row_cell[order[i] // width]
            c = col_cell[order[i] % width]
            if r >= 0 and c >= 0:
                counts[k, r, c] += 1
    return counts


@numba.njit(cache=True)
def _named_weight_cells(
    depth, terrain, object_id, named_terrain, named_object, far_depth_m, power, row_cell, col_cell, shape
):
    """(rows, columns) sums per cell of m_p w(d_p), w(d) = min(1, d / far_depth_m) ** power;
    ``named_object`` is indexed by object id + 1 (0: no object). A whole power up to 16 is taken by
    repeated multiplication (equal to pow up to a few ulp, and ~10x faster)."""
    sums = np.zeros(shape)
    whole = int(power) if power == np.floor(power) and 0.0 <= power <= 16.0 else -1
    n_objects = named_object.size - 1
    height, width = depth.shape
    for v in range(height):
        r = row_cell[v]
        if r < 0:
            continue
        for u in range(width):
            c = col_cell[u]
            if c < 0:
                continue
            o = object_id[v, u]
            if not (named_terrain[terrain[v, u]] or (0 <= o < n_objects and named_object[o + 1])):
                continue
            d = np.float64(depth[v, u])
            x = 1.0 if d != d else min(1.0, max(d, 0.0) / far_depth_m)
            if whole < 0:
                sums[r, c] += x**power
            else:
                weight = 1.0
                for _ in range(whole):
                    weight *= x
                sums[r, c] += weight
    return sums


@numba.njit(cache=True)
def _sector_counts(depth, terrain, top, columns, near_min_m, near_max_m):
    """Per sector (columns (S, 2), rows from ``top``): (S, 256) counts of the near-field pixels of
    each class, and the least and greatest depth of its curb pixels (+inf, -inf if none)."""
    n_sectors = columns.shape[0]
    counts = np.zeros((n_sectors, 256), dtype=np.int64)
    curb_min_m = np.full(n_sectors, np.inf)
    curb_max_m = np.full(n_sectors, -np.inf)
    for i in range(n_sectors):
        for v in range(top, depth.shape[0]):
            for u in range(columns[i, 0], columns[i, 1]):
                t = terrain[v, u]
                d = np.float64(depth[v, u])
                d = np.inf if d != d else max(d, 0.0)
                if t == SKY or d < near_min_m or d > near_max_m:
                    continue
                counts[i, t] += 1
                if t == _CURB:
                    curb_min_m[i] = min(curb_min_m[i], d)
                    curb_max_m[i] = max(curb_max_m[i], d)
    return counts, curb_min_m, curb_max_m
