"""Sim-grounded perception: TARIC's ``Perception`` from the simulator's rendered labels (paper Sec. III-A).

The offline stand-in for the VLM. It reads the frame the simulator attaches to every observation,
``obs.extras["frame"]`` (duck-typed: ``depth_m`` (H, W) z-depth in metres, +inf for sky;
``terrain`` (H, W) uint8 ``Terrain`` class, 255 for sky; ``object_id`` (H, W) index into
``world.objects``, -1 for none), and answers the navigator's three questions from ground truth
through a documented noise model. All randomness comes from the ``rng`` given to the constructor,
drawn in a fixed order per call (listed below): the same seed, frames and calls give the same
scores. The symbols below are the fields of ``SimPerceptionConfig``.

**Profiles.** A profile is one ``SimPerceptionConfig``; ``PROFILES`` holds the named ones and the
reason for every value that differs from the default, each field's docstring the reason for its
default. The anchors are outside figures only, never a navigation method's results: Johnson's
criteria and the target transfer probability function for detection by apparent size, POPE's
hallucination rates for false positives, and the paper's Table II (traversability IoU of the sector
answers against the simulator's ground truth: Qwen3-VL-4B 0.74, GPT-4o 0.85) for the sector noise.
``"qwen3-vl-4b"`` (``DEFAULT_PROFILE``, equal to ``SimPerceptionConfig()``) is the paper's own
model; ``"gpt-4o"`` the stronger online model of Table II; ``"harsh"`` a weaker model for
sensitivity studies. ``SimPerceptionConfig.fingerprint()`` identifies a profile in run records.

**Instruction.** "<verb> ... to the <goal>. <route description>" is split by
``taric.perception.vlm.split_instruction``; an instruction without "to (the)" is tried as
"<find | reach | locate | visit | approach | toward(s)> the <goal>. <route>". A goal phrase is cut
at a spatial preposition ("library near the lake" -> "library"; the cut part leads the route).
Words are lower-cased, singularised and stripped of stop words. The goal phrase is matched to the
world object sharing most words with it (its name and ``words``; ties: higher Jaccard overlap, then
a POI, then the lower index); a match needs a shared word that is not a colour. No match: the
phrase names no known object, and every object is clutter to it. The exploration phrase names (a)
the objects it calls *by name*: its content words, in order, contain the object's name, or the last
two words of a longer name, as one run ("past the water tower" names the "old water tower"; "the
tower" names no tower, and "the clock tower" not the water tower: a shared word is not a name), an
object of kind "area" or "removed" never (they have no pixels); and (b) the terrain classes of its
terrain words among the words no name took ("path" -> DIRT, PAVED; "road" -> PAVED; "lawn",
"grass" -> GRASS; "woods", "forest" -> TREE; "lake", "river", "water" -> WATER; "bridge" -> BRIDGE;
see ``TERRAIN_WORDS``; "the stone bridge" names the bridge, not every bridge deck).

**Detection by apparent size.** Whether the model makes out an object in a tile depends on the
object's size there in pixels, as for a human observer (Johnson, "Analysis of image forming
systems", 1958; the target transfer probability function of the US Army's ACQUIRE and NVThermIP
models). With n the object's pixels in the tile, its critical dimension is sqrt(n) pixels, i.e.
N = sqrt(n) / 2 resolvable cycles (a cycle is a pair of pixels), and the object is recognised with
probability

    P(N) = (N / N50)^E / (1 + (N / N50)^E),   E = 2.7 + 0.7 N / N50,

N50 = ``recognition_cycles`` (Johnson's 4 cycles for recognition: 4 % at 8 px, 50 % at 64 px, i.e.
8 x 8 px, 94 % at 256 px; 0 recognises every object with a pixel). The pixels are those of the
camera image, not of a tile's crop: enlarging a crop adds no resolution. A *part* (an object with
``WorldObject.part_of`` = k >= 0, e.g. "red library entrance" of the library) is recognised
together with its host: in a tile where the part has pixels, n is the part's pixels plus the
host's pixels there (at range a model sees the library, not its door). A tile of the host without
the part is not the part: there the host responds only as the object it is (below).

**Goal tiles** (phrase = the goal phrase). One ``score_tiles`` call is one question about one
image (a VLM answers the whole pyramid in one request). In it, a set of objects is *taken for the
goal*: the goal (the matched object) always; a *distractor* j, an object sharing words or colour with
the goal, with probability

    a_j = a0_j / (1 + N_j / n_res),
    a0_j = min(``distractor_max``, w_word |T_j & T_g| / |T_g| + w_colour max(0, 1 - |c_j - c_g| / r)),

T the word sets (T_g: the phrase's and the goal object's words), c the RGB colours, r =
``colour_radius``, w = ``distractor_word_weight``, ``distractor_colour_weight``, n_res =
``distractor_resolve_px``, N_j the distractor's pixels in the whole frame: the confusion falls with
its apparent size, a red blob of a few dozen pixels may be the red entrance asked for, a red kiosk
filling a tile is plainly a kiosk (a VLM sees an object's category once it spans a few of its image
tokens; Qwen-VL models merge 28 x 28 or 32 x 32 px into one token), and the model sees the whole
object, so a tile holding only the edge of a large kiosk is not read as the entrance either; and,
with probability h = ``hallucination_rate``, one piece of *clutter*, anything else in the frame
(buildings, rocks, other landmarks, distractors, the other goals), drawn in proportion to P of its
pixels in the frame (its host's added for a part; the model must make it out to mistake it): the
model answers "yes" for the absent goal at the rate POPE measures per question (Li et al.,
"Evaluating Object Hallucination in Large Vision-Language Models", EMNLP 2023: under its popular and
adversarial sampling, models answer "yes" for an absent object roughly 5-15 % of the time, more
where co-occurring objects are in view). Tree and bush columns are terrain, not objects, and are
never clutter: POPE measures the hallucination of *things* (COCO object classes) in a scene, not of
an object in vegetation. Every object taken responds in each tile i where the model recognises it;
with n_ij its pixels there (the host's added for a part), u_ij ~ U(0, 1) and eps_ij ~ N(0,
``size_log_std``) a misjudged apparent size,

    e_ij = [u_ij < P(N_ij)] * s_max * (1 - exp(-n_ij exp(eps_ij) / n0)),

s_max = ``goal_max_score``, n0 = ``goal_saturation_px``: a recognised object responds with a
confidence that grows with its size over the same range as P (n0 = 64 px, the size recognised half
the time, gives 63 % of s_max), so a barely recognised goal is a weak peak. A distractor is thus
confused for the goal only when seen (P rises with its size in the tile) and less once it is
resolved (a_j falls with its size in the frame). Objects combine by a noisy OR,
e_i = 1 - prod_j (1 - e_ij), and the score is s_i = clip(e_i + b_i, 0, 1) with background
b_i ~ N(``background_mean``, ``background_std``). Draws, per call, over the k objects with pixels
in the frame in index order (those with a0_j = 0 left out when h = 0): the confusion (k uniforms,
one per object; distractor j is taken iff its draw is < a_j), the hallucination (one uniform, < h)
and its object (one uniform, by inverse transform of the weights in index order), u (k x tiles),
eps (k x tiles); then the exploration draws if the phrase uses them, then b.

**Exploration tiles** (phrase = the exploration phrase). A pixel p counts, m_p = 1, when it shows a
named terrain class, or a named landmark object the model recognises in that tile (u_ik < P(N_ik),
the same law, n_ik the landmark's pixels in the tile, its host's added for a part: a route's "water
tower" must be made out to be followed, while terrain is judged by its extent, not recognised as a
thing). Far pixels weigh more (a direction cue, not a floor cue), w(d) = min(1, d /
``far_depth_m``) ** ``far_weight_power``: a strip of ground covers pixels in proportion to 1 / d^3
per metre of depth, so the default power 3 makes a path count by its length in view (up to
``far_depth_m``), not by how close it is. Over the A_i pixels of tile i,

    f_i = sum_p m_p w(d_p) / A_i,   e_i = s_max_e * (1 - exp(-f_i * exp(eps_i) / f0)),

s_max_e = ``exploration_max_score``, f0 = ``exploration_saturation``, eps_i ~ N(0, ``size_log_std``),
plus the same background b_i. Draws: u (named landmarks in the frame x tiles, index order), then eps.
A phrase that is neither (or both, when the instruction did not split) gets the noisy OR of the goal
and exploration responses.

**Sectors.** Sector i spans the pixel columns of ``sector_columns_px`` (index 0 leftmost) over the
lower ``near_field_fraction`` of the image; its near field is the non-sky pixels there with depth
in [``near_min_m``, ``near_max_m``]. Fewer than ``min_near_share`` of the region's pixels (looking
over a drop, at the sky, or at a wall closer than ``near_min_m``): s_i = 0 (unknown = not
traversable). Otherwise, with t_p = ``TERRAIN[class].traversability`` of the near-field pixels,

    m_i = (1 - alpha) mean(t) + alpha quantile_q(t),   or v_i ~ U(0, 1) with probability f,
    s_i = clip(min(min(m_i, cap_i) + sigma_i z_i, cap_i), 0, 1),   z_i ~ N(0, 1),
    sigma_i = sigma_0 + sigma_mix * H_i + sigma_curb * g_i,

alpha = ``quantile_weight``, q = ``low_quantile``: with the default alpha = 1, q = 1/2 the score is
the median traversability, so that the noise-free model calls a sector traversable exactly when most
of its near field is (the *sector oracle* of ``taric.eval.iou``, the best a sector-level answer can
do); a lower q makes a model more cautious (an obstacle on more than a share q of the near field
pulls the score down to its traversability). f = ``misjudge_rate``: a gross misjudgement, an answer
unrelated to the sector (in an overlay prompt a VLM misreads which numbered sector it is scoring, or
takes a shadow for water). sigma_0 = ``sector_std``, sigma_mix = ``mixed_std``, sigma_curb =
``curb_std``. H_i = (ground share) * (1 - sum_c p_c^2) is the class impurity among ground classes
(grass next to pavement; solid obstacles and water are unambiguous). g_i = min(1, curb share /
``curb_share_ref``) * min(1, depth span of the curb pixels / near band) is high for a curb seen at a
glancing angle (running away from the camera). A barrier, a class less traversable than
``barrier_traversability`` on at least ``barrier_share`` of the near-field pixels no deeper than
``barrier_range_m`` (a curb line, a trunk, the shore close ahead), caps the score at its
traversability + ``barrier_margin``, before and after the noise: the sector prompt asks how safely
the robot can drive through the sector and scores "curbs too high to climb" and trees in the way 0
(``taric.perception.prompts``), and the paper's failure mode 3 is *over-conservative* grounding at
curbs, so a model that sees a barrier in the way does not rate the sector free, and its noise never
lifts the sector through the barrier. Farther barriers count by their pixels like any class (the
median). The profile's noise (sigma, f) and its caution (``barrier_share``, ``barrier_range_m``)
are what take the noise-free median from the sector oracle's IoU down to the profile's Table II
figure. Draws, per call: z, then the misjudgement's u ~ U(0, 1) (misjudged iff u_i < f), then v,
n_sectors each.

**Implementation** (exact, nothing above is approximated; the draws are those of a per-pixel
implementation, in the same order). The three calls of a navigator step share one frame, so
per-frame work is done once and cached by the frame's identity (the frame object and its three
arrays: a frame must not be changed in place between calls; the renderer returns fresh arrays per
frame). The edges of a set of boxes cut the image into a grid of cells; numba kernels (compiled once,
cached on disk) count each present object's pixels and sum m_p w(d_p) per cell (the named terrain's
and each named landmark's apart), and a summed-area table of the cells gives every box's sum
(integer, so exact, for the pixel counts n_ij). The sector kernel counts the near-field pixels of
each class per sector: the mean, H_i and quantile_q(t) follow from these class counts, the quantile
as ``np.quantile``'s linear interpolation between the same two order statistics, read off the
cumulative counts in order of traversability.

**Run frames.** A ``taric.sim.render.RunFrame`` (what the benchmark renders: one record per cell a
column's march fills, a few thousand to ~20,000 instead of 307,200 pixels) is read without building
its pixels: the same three statistics are summed over the runs by kernels of their own. A run's
labels are constant and its depth per row follows from its two numbers (``run_depth_m``, the
renderer's arithmetic), rounded to float32 as a pixel frame stores it; it falls with the row over
the rows that see a cell's top and is constant over its front face, so the rows of a run inside a
depth band are an interval, found from a guess (yn is linear in the row) checked against the exact
depths. The object pixel counts per cell and the sectors' class counts, reach counts and curb
depths are those of the pixel frame exactly, and so are the sector scores. The depth weights of a
top plane are summed in closed form (suffix sums of 1 / yn ** power over the rows), equal to the
pixel sums up to float rounding (~1e-7 relative: the pixel path rounds each depth to float32 first).
The draws are the same, in the same order. ``tests/test_sim_perception.py`` checks both on views of
both scenes, the goal 100-500 m away among them.
"""

from __future__ import annotations

import hashlib
import json
import math
import operator
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields, replace

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from taric.perception.base import Perception
from taric.perception.vlm import split_instruction
from taric.sim.render import RunFrame, run_depth_m
from taric.sim.world import TERRAIN, Terrain, World
from taric.traversability import sector_columns_px
from taric.types import Observation, Phrases

__all__ = [
    "DEFAULT_PROFILE",
    "PROFILES",
    "SKY",
    "TERRAIN_WORDS",
    "SimPerception",
    "SimPerceptionConfig",
    "recognition_probability",
    "split_goal_route",
]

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


def recognition_probability(pixels: ArrayLike, recognition_cycles: float = 4.0) -> NDArray[np.float64]:
    """P(N) of an object of ``pixels`` pixels (N = sqrt(pixels) / 2 cycles), the target transfer
    probability function P = (N / N50)^E / (1 + (N / N50)^E), E = 2.7 + 0.7 N / N50 (module docstring);
    0 for no pixels, 1 for any pixel when N50 = 0."""
    n = np.asarray(pixels, dtype=np.float64)
    if recognition_cycles <= 0.0:
        return (n > 0.0).astype(np.float64)
    x = np.sqrt(np.maximum(n, 0.0)) / (2.0 * recognition_cycles)  # N / N50
    with np.errstate(divide="ignore", over="ignore"):
        exponent = (2.7 + 0.7 * x) * np.log(x)
        return np.where(n > 0.0, 1.0 / (1.0 + np.exp(-exponent)), 0.0)


def _real(value: object) -> bool:
    return (
        isinstance(value, (int, float, np.integer, np.floating))
        and not isinstance(value, bool)
        and not (isinstance(value, float) and math.isnan(value))
    )


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


@dataclass(frozen=True, kw_only=True)
class SimPerceptionConfig:
    """One perception profile: the noise model of ``SimPerception`` (module docstring).

    The defaults are the ``"qwen3-vl-4b"`` profile (``DEFAULT_PROFILE``); each field's docstring gives
    the reason for its value. Scores are unitless in [0, 1].
    """

    # -- goal tiles --
    recognition_cycles: float = 4.0
    """N50, cycles across the object's critical dimension at which it is recognised half the time:
    Johnson's criterion for *recognition* (1958; detection 1, recognition 4, identification 6.4 cycles),
    the N50 of the ACQUIRE/NVThermIP target transfer probability function. A goal phrase names a kind
    of thing ("wooden pavilion"), which is recognition. 0: every object with a pixel is recognised."""
    goal_max_score: float = 0.9
    """s_max: response of a tile the goal fills. Below 1: a VLM's relevance scores stop short of
    certainty, and the gap leaves room for the background noise above a full tile."""
    goal_saturation_px: float = 64.0
    """n0, pixels: a recognised object's response reaches 63 % of s_max at this size in a tile, the
    size recognised half the time at N50 = 4 cycles (8 x 8 px), so that confidence and recognition
    grow over the same range of sizes (a goal made out at 8 px is a weak peak, at 256 px a firm one)."""
    size_log_std: float = 0.5
    """Std of the log-normal factor on the apparent size (pixels or weighted fraction) of a response:
    the model misjudges how much of a tile an object fills by a factor of about 1.6 either way."""
    background_mean: float = 0.05
    """Mean of the per-tile background score: a VLM asked to score tiles gives the empty ones small
    non-zero numbers."""
    background_std: float = 0.03
    """Std of the per-tile background score: small enough that an empty view passes the paper's
    visibility gate (peakedness > 1.5) in well under 2 % of the frames."""
    hallucination_rate: float = 0.08
    """h: probability per question (one ``score_tiles`` call) that the model answers "yes" for the
    absent goal on a piece of clutter in view. POPE (Li et al., EMNLP 2023): under its popular and
    adversarial sampling, LVLMs answer "yes" for an absent object roughly 5-15 % of the time; 0.08
    for a 4B model, between the best-grounded models at the low end and the instruction-tuned ones
    that over-answer "yes"."""
    distractor_word_weight: float = 0.5
    """Confusion a0 per unit share of the goal's words an object carries: an object sharing every
    word but the goal's own name reads as the goal about half the time when unresolved."""
    distractor_colour_weight: float = 0.25
    """Confusion a0 of an object with exactly the goal's colour: colour is a weaker cue than a word
    ("red" kiosk vs "red" entrance), half the weight of a word."""
    distractor_max: float = 0.6
    """Cap of a distractor's confusion a0_j (the goal's is 1): a distractor is never as likely as the
    goal itself to be called the goal."""
    distractor_resolve_px: float = 200.0
    """n_res, pixels: a distractor's confusion a_j halves at this apparent size in the whole frame (a
    14 x 14 px blob, a quarter of one 28 x 28 px Qwen-VL token); ``math.inf`` keeps it constant."""
    colour_radius: float = 60.0
    """RGB distance (0-255 units) at which colour similarity falls to 0: about a quarter of the RGB
    range, the distance between a clearly red and a clearly orange or brown object."""
    # -- exploration tiles --
    exploration_max_score: float = 0.9
    """s_max_e: response of a tile full of far named terrain or landmarks (as s_max)."""
    exploration_saturation: float = 0.002
    """f0: depth-weighted named-pixel fraction at which the response reaches 63 % of s_max_e: a
    path's far end, about 150 full-weight pixels in a quarter of a 640 x 480 image, already marks
    its direction."""
    far_depth_m: float = 40.0
    """Depth from which a pixel has full weight, m: beyond the near field the sectors judge, where
    the route's direction, not the ground underfoot, is what a pixel says."""
    far_weight_power: float = 3.0
    """Exponent of the depth weight w(d) = min(1, d / far_depth_m) ** power: a strip of ground covers
    pixels in proportion to 1 / d^3 per metre, so power 3 counts a path by its length in view."""
    # -- sectors --
    barrier_share: float = 0.05
    """A class below ``barrier_traversability`` on at least this share of a sector's near field within
    ``barrier_range_m`` is a barrier the model sees in the way (a curb line, a trunk, the shore close
    ahead: a 0.5 m curb line across the sector 3-3.5 m ahead holds about 7 % of it at 640 x 480).
    Calibrated with the noise to the paper's Table II."""
    barrier_range_m: float = 4.0
    """Barriers are judged on the near field up to this depth, m: the sector prompt asks about "the
    ground a few metres ahead" (``taric.perception.prompts``), and 4 m is what the wheeled robot
    covers between two answers (one every 2.8 s at 1.5 m/s). Beyond it a thin barrier is a few pixel
    rows that the rest of the ground outweighs (Table II's IoU counts pixels, and a curb line between
    sidewalk and road, both traversable, is in most suburban views); it is judged again, nearer, in
    the next answers. ``near_max_m``: the whole near field."""
    barrier_traversability: float = 0.5
    """Classes less traversable than this can be barriers: the legged robot's threshold, below which
    no platform drives (curb 0.3, rough ground 0.35, bush, trees, water, buildings)."""
    barrier_margin: float = 0.2
    """A barrier caps the sector's score at its traversability plus this (a curb, 0.3, caps at 0.5:
    out for the wheeled robot's 0.7, borderline for the legged robot's 0.5, which can step up one)."""
    near_min_m: float = 0.5
    """Near edge of the near-field depth band, m: from the closest ground a forward camera sees (about
    1 m for a camera 0.8 m up with a 90 deg field of view), so that a curb or a trunk right beside the
    robot still blocks its sector."""
    near_max_m: float = 12.0
    """Far edge, m. Far enough to stay predictive: the navigator applies a result 2.8 s after its
    capture and the next one arrives 2.8 s later, so the robot is 2-5 m past the capture pose before
    it acts on it (paper failure mode 4: the reactive horizon is bounded by the VLM refresh); the IoU
    region of ``taric.eval.iou`` ends there too."""
    near_field_fraction: float = 0.5
    """Sectors look at this lower fraction of the image (as ``VLMConfig.near_field_fraction``)."""
    min_near_share: float = 0.05
    """A sector with fewer near-field pixels than this share of its region scores 0 (unknown): a view
    over a drop or into a wall shows the model no ground to judge."""
    low_quantile: float = 0.5
    """q of the quantile blended in: 1/2, the median, makes the noise-free answer the majority of the
    near field, the sector oracle (a VLM rates a sector by what most of it shows)."""
    quantile_weight: float = 1.0
    """alpha: weight of the quantile against the mean. 1: the median alone (the mean would let a
    tree beside a path, traversability 0, drag a mostly free sector below the threshold)."""
    sector_std: float = 0.05
    """sigma_0: noise std on any sector. Calibrated with ``misjudge_rate`` and ``barrier_share`` so
    that the pooled sector IoU (Wild and Suburban, both platforms) is Table II's 0.74 for Qwen3-VL-4B.
    Both platforms, because Table II names none, and on the Scout Mini alone even the sector oracle
    is below 0.74 in Wild (0.66; ``taric report`` shows each platform, docs/decisions.md)."""
    mixed_std: float = 0.2
    """sigma_mix: extra std per unit class impurity of the ground (grass next to pavement): mixed
    ground is where judgements differ most (at H = 0.5, two classes half and half, +0.1)."""
    curb_std: float = 0.15
    """sigma_curb: extra std of a curb seen at a glancing angle, the hardest case for a VLM (paper
    failure mode 3)."""
    curb_share_ref: float = 0.05
    """Curb share of the near field from which a curb counts fully in g_i (a curb line along a
    sidewalk close by)."""
    misjudge_rate: float = 0.05
    """f: probability of a gross misjudgement per sector (the answer replaced by v ~ U(0, 1)): a
    misread sector number in an overlay prompt, a shadow taken for water. Calibrated with
    ``sector_std`` to Table II: one sector answer in 20."""

    def __post_init__(self) -> None:
        positive = (
            "goal_saturation_px",
            "colour_radius",
            "exploration_saturation",
            "far_depth_m",
            "distractor_resolve_px",
            "curb_share_ref",
            "barrier_range_m",
        )
        for name in positive:
            value = getattr(self, name)
            _require(_real(value) and value > 0.0, f"{name} must be > 0, actual value: {value!r}")
        unit = (
            "goal_max_score",
            "exploration_max_score",
            "distractor_max",
            "background_mean",
            "hallucination_rate",
            "low_quantile",
            "quantile_weight",
            "min_near_share",
            "misjudge_rate",
        )
        for name in unit:
            value = getattr(self, name)
            _require(
                _real(value) and 0.0 <= value <= 1.0, f"{name} must be in [0, 1], actual value: {value!r}"
            )
        non_negative = (
            "recognition_cycles",
            "size_log_std",
            "background_std",
            "distractor_word_weight",
            "distractor_colour_weight",
            "far_weight_power",
            "sector_std",
            "mixed_std",
            "curb_std",
            "barrier_share",
            "barrier_traversability",
            "barrier_margin",
        )
        for name in non_negative:
            value = getattr(self, name)
            _require(_real(value) and value >= 0.0, f"{name} must be >= 0, actual value: {value!r}")
        _require(
            math.isfinite(self.recognition_cycles),
            f"recognition_cycles must be finite, actual value: {self.recognition_cycles!r}",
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

    @classmethod
    def profile(cls, name: str) -> SimPerceptionConfig:
        """The named profile of ``PROFILES``; ValueError naming the valid ones otherwise."""
        if not isinstance(name, str) or name not in PROFILES:
            raise ValueError(f"unknown perception profile {name!r}; valid profiles: {sorted(PROFILES)}")
        return PROFILES[name]

    def fingerprint(self) -> str:
        """Short hex digest (12 digits of sha256) of the field values sorted by field name: the same
        for equal configs, different when any value differs; for run records."""
        values = sorted((f.name, getattr(self, f.name)) for f in fields(self))
        text = json.dumps(values, allow_nan=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:12]


DEFAULT_PROFILE = "qwen3-vl-4b"
"""The profile of ``SimPerceptionConfig()``: the paper's own VLM (Qwen3-VL-4B, paper Sec. IV)."""

PROFILES: dict[str, SimPerceptionConfig] = {
    DEFAULT_PROFILE: SimPerceptionConfig(),
    # GPT-4o (paper Table II: IoU 0.85, at the sector oracle's IoU of these scenes, so as little
    # sector noise as leaves the answers noisy at all). Recognition by apparent size is the same
    # (Johnson's criteria are about the pixels, which are the camera's; GPT-4o sees no finer detail
    # than the 640 x 480 image holds); hallucination at POPE's low end.
    "gpt-4o": replace(
        SimPerceptionConfig(),
        hallucination_rate=0.04,  # POPE's low end: the best-grounded models, ~5 % or less
        barrier_share=0.3,  # a barrier caps only where it dominates the ground close ahead (calibrated)
        sector_std=0.02,  # calibrated to Table II's 0.85 with the values below
        mixed_std=0.05,  # a quarter of the 4B model's uncertainty on mixed ground
        curb_std=0.1,
        misjudge_rate=0.005,  # one sector answer in 200
    ),
    # A weaker model for sensitivity studies: IoU about 0.6 (below Table II's weakest, 0.74),
    # identification-level recognition, POPE's high end, caution over the whole near field.
    "harsh": replace(
        SimPerceptionConfig(),
        recognition_cycles=6.4,  # Johnson's identification criterion: the goal must be told from its kind
        goal_saturation_px=164.0,  # (2 * 6.4)^2 px: recognised half the time, as n0 = 64 px at N50 = 4
        hallucination_rate=0.15,  # POPE's high end: models that over-answer "yes"
        barrier_share=0.1,  # a barrier on a tenth of the near field caps the sector ...
        barrier_range_m=12.0,  # ... wherever it lies in the near field
        low_quantile=0.4,  # an obstacle on 40 % of the near field drags the score down
        sector_std=0.08,
        mixed_std=0.3,
        curb_std=0.2,
        misjudge_rate=0.1,  # one sector answer in 10
    ),
}
"""The named profiles (module docstring); each value that differs from the default has its reason
beside it, the defaults theirs in ``SimPerceptionConfig``."""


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
    return frozenset(_token_run(text if isinstance(text, str) else " ".join(text)))


def _token_run(text: str) -> tuple[str, ...]:
    """The content words of a text in order (as ``_tokens``)."""
    return tuple(_singular(w) for w in _TOKEN.findall(text.lower()) if w not in _STOP_WORDS)


def _find_run(words: tuple[str, ...], run: tuple[str, ...]) -> int:
    """Index where ``run`` starts in ``words`` as a contiguous run, -1 if nowhere."""
    n = len(run)
    return next((i for i in range(len(words) - n + 1) if words[i : i + n] == run), -1)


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
    """(n_objects,) a0_j of the goal response (1 for the goal)."""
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
        self._object_names = [
            () if o.kind in ("area", "removed") else _token_run(o.name) for o in world.objects
        ]
        """The content words of each object's name in order, () for objects without pixels."""
        self._colours = np.array([o.colour for o in world.objects], dtype=np.float64).reshape(-1, 3)
        self._host = np.array([getattr(o, "part_of", -1) for o in world.objects], dtype=np.int64)
        """(n_objects,) the structure each object is part of, -1 for none (``WorldObject.part_of``)."""
        self.phrases: Phrases | None = None
        self._models: dict[str, _PhraseModel] = {}
        self._frame_cache: _FrameData | None = None
        self._cells_cache: dict[tuple[int, int, bytes], _Cells] = {}
        self._suffix_cache: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self._bounds_cache: dict[tuple, NDArray[np.int64]] = {}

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
        """Indices of the objects an exploration phrase names by name (module docstring)."""
        return self._name_matches(phrase)[0]

    def named_terrain(self, phrase: str) -> tuple[Terrain, ...]:
        """Terrain classes an exploration phrase names by the words no name took, in ``Terrain`` order."""
        return self._name_matches(phrase)[1]

    def _name_matches(self, phrase: str) -> tuple[tuple[int, ...], tuple[Terrain, ...]]:
        words = _token_run(phrase)
        taken = np.zeros(len(words), dtype=bool)
        named = []
        for index, name in enumerate(self._object_names):
            if not name:
                continue
            start = _find_run(words, name)
            if start < 0 and len(name) > 2:
                name = name[-2:]
                start = _find_run(words, name)
            if start >= 0:
                named.append(index)
                taken[start : start + len(name)] = True
        terrain = {
            t
            for word, used in zip(words, taken, strict=True)
            if not used
            for t in TERRAIN_WORDS.get(word, ())
        }
        return tuple(named), tuple(sorted(terrain))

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
        bounds = self._bounds(boxes_px, obs.camera.width, obs.camera.height)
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
        """Noisy OR over the objects taken for the goal in this call of
        e_ij = [u_ij < P(N_ij)] s_max (1 - exp(-n_ij exp(eps_ij) / n0)) (module docstring)."""
        cfg = self.config
        n_boxes = len(cells.corners)
        hallucination = cfg.hallucination_rate
        relevant = np.flatnonzero(frame.present & ((model.gain > 0.0) | (hallucination > 0.0)))
        if relevant.size == 0 or n_boxes == 0:
            return np.zeros(n_boxes)
        counts = self._object_box_counts(frame, cells, relevant)  # (k, N): n_ij, host pixels added
        in_frame = frame.in_frame  # each object's pixels in the whole frame
        own = in_frame[relevant]  # N_j
        hosts, with_host = self._hosts_in(frame, relevant)
        whole = own + np.where(with_host, in_frame[np.maximum(hosts, 0)], 0)
        confused = self.rng.random(relevant.size)
        hallucinated, pick = self.rng.random(2)
        draw = self.rng.random(counts.shape)
        size_noise = self.rng.normal(0.0, cfg.size_log_std, counts.shape)
        goal = relevant == (-1 if model.goal_index is None else model.goal_index)
        # a distractor is taken for the goal with a confusion that falls with its size in the whole
        # frame (the model sees the whole object, not one tile of it)
        taken = goal | (confused < model.gain[relevant] / (1.0 + own / cfg.distractor_resolve_px))
        # POPE: with probability h the model answers "yes" for the absent goal, on one clutter object
        weight = np.where(goal, 0.0, recognition_probability(whole, cfg.recognition_cycles))
        total = weight.sum()
        if hallucinated < hallucination and total > 0.0:
            taken[
                min(int(np.searchsorted(np.cumsum(weight), pick * total, side="right")), taken.size - 1)
            ] = True
        seen = taken[:, None] & (draw < recognition_probability(counts, cfg.recognition_cycles))
        response = (
            seen * cfg.goal_max_score * -np.expm1(-counts * np.exp(size_noise) / cfg.goal_saturation_px)
        )
        return 1.0 - np.prod(1.0 - response, axis=0)

    def _hosts_in(
        self, frame: _FrameData, objects: NDArray[np.int64]
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """(the host of each of ``objects``, -1 for none; whether that host has pixels in the frame)."""
        hosts = self._host[objects]
        return hosts, (hosts >= 0) & frame.present[np.maximum(hosts, 0)]

    def _object_box_counts(
        self, frame: _FrameData, cells: _Cells, objects: NDArray[np.int64]
    ) -> NDArray[np.float64]:
        """(k, N) pixels of each of the k ``objects`` in each box, a part's host's pixels added in the
        boxes where the part has pixels (module docstring); exact integers, as floats."""
        hosts, with_host = self._hosts_in(frame, objects)
        wanted = np.unique(np.concatenate([objects, hosts[with_host]]))
        if frame.runs is not None:
            runs = frame.runs
            slot = np.full(len(frame.present) + 1, -1, dtype=np.int64)  # indexed by object id + 1
            slot[wanted + 1] = np.arange(wanted.size)
            cell_counts = _run_object_cell_counts(
                runs.first,
                runs.end,
                runs.v0,
                runs.v1,
                runs.run_object,
                slot,
                wanted.size,
                cells.row_cell,
                cells.col_cell,
                cells.next_row,
                cells.shape,
            )
        else:
            cell_counts = _object_cell_counts(
                frame.pixel_order,
                frame.pixel_start,
                wanted,
                frame.width,
                cells.row_cell,
                cells.col_cell,
                cells.shape,
            )
        counts = cells.box_sums(cell_counts)  # exact integer sums
        own = counts[np.searchsorted(wanted, objects)]
        if with_host.any():
            host = counts[np.searchsorted(wanted, np.where(with_host, hosts, objects))]
            own = own + np.where(with_host[:, None] & (own > 0), host, 0)
        return own.astype(np.float64)

    def _exploration_evidence(
        self, frame: _FrameData, bounds: NDArray[np.int64], cells: _Cells, model: _PhraseModel
    ) -> NDArray[np.float64]:
        """e_i = s_max_e (1 - exp(-f_i exp(eps_i) / f0)), f_i the depth-weighted share of named terrain
        and of the named landmarks recognised in the tile."""
        cfg = self.config
        landmarks = np.flatnonzero(frame.present & model.landmark[1:])
        slot = np.full(len(model.landmark), -1, dtype=np.int64)  # indexed by object id + 1
        slot[landmarks + 1] = np.arange(landmarks.size)
        if frame.runs is not None:
            runs = frame.runs
            cell_sums = _run_named_weight_cells(
                runs.first,
                runs.end,
                runs.v0,
                runs.v1,
                runs.run_terrain,
                runs.run_object,
                runs.depth_face,
                runs.drop,
                runs.yn,
                runs.inv_yn,
                self._power_suffix(runs.inv_yn),
                model.terrain,
                slot,
                landmarks.size,
                cfg.far_depth_m,
                cfg.far_weight_power,
                cells.row_cell,
                cells.col_cell,
                cells.next_row,
                cells.shape,
            )
        else:
            cell_sums = _named_weight_cells(
                frame.depth_m,
                frame.terrain,
                frame.object_id,
                model.terrain,
                slot,
                landmarks.size,
                cfg.far_depth_m,
                cfg.far_weight_power,
                cells.row_cell,
                cells.col_cell,
                cells.shape,
            )
        sums = np.maximum(cells.box_sums(cell_sums), 0.0)  # table differences may round below 0
        named = sums[0]
        if landmarks.size:
            counts = self._object_box_counts(frame, cells, landmarks)
            seen = self.rng.random(counts.shape) < recognition_probability(counts, cfg.recognition_cycles)
            named = named + np.sum(np.where(seen, sums[1:], 0.0), axis=0)
        area = (bounds[:, 2] - bounds[:, 0]) * (bounds[:, 3] - bounds[:, 1])
        share = np.divide(named, area, out=np.zeros(len(bounds)), where=area > 0)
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
        if frame.runs is not None:
            runs = frame.runs
            counts, reach, curb_min_m, curb_max_m = _run_sector_counts(
                runs.first,
                runs.end,
                runs.v0,
                runs.v1,
                runs.run_terrain,
                runs.depth_face,
                runs.drop,
                runs.yn,
                runs.inv_yn,
                top,
                columns,
                cfg.near_min_m,
                cfg.near_max_m,
                cfg.barrier_range_m,
            )
        else:
            counts, reach, curb_min_m, curb_max_m = _sector_counts(
                frame.depth_m,
                frame.terrain,
                top,
                columns,
                cfg.near_min_m,
                cfg.near_max_m,
                cfg.barrier_range_m,
            )
        region = (obs.camera.height - top) * np.maximum(0, columns[:, 1] - columns[:, 0])
        known = counts.sum(axis=1) >= np.maximum(1.0, cfg.min_near_share * region)
        curb_span_m = np.where(counts[:, _CURB] > 0, curb_max_m - curb_min_m, 0.0)
        base, std, cap = self._sector_statistics(counts, reach, curb_span_m)
        noise = self.rng.standard_normal(n_sectors)
        misjudged = self.rng.random(n_sectors) < cfg.misjudge_rate
        guess = self.rng.random(n_sectors)
        base = np.where(misjudged, np.minimum(guess, cap), base)
        return np.where(known, np.clip(np.minimum(base + std * noise, cap), 0.0, 1.0), 0.0)

    def _sector_statistics(
        self, counts: NDArray[np.int64], reach: NDArray[np.int64], curb_span_m: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(capped mean-quantile blend, noise std sigma_i, barrier cap or +inf) of each sector from
        its near-field class counts (S, 256), those of the near field within ``barrier_range_m``
        (S, 256) and the depth span of its curb pixels; meaningless where a sector has no pixels."""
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
        present = reach / np.maximum(reach.sum(axis=1), 1)[:, None] >= cfg.barrier_share
        present &= reach > 0
        barrier = np.where(present & (cfg.barrier_traversability > _TRAVERSABILITY), _TRAVERSABILITY, np.inf)
        cap = barrier.min(axis=1) + cfg.barrier_margin
        return np.minimum(blend, cap), sigma, cap

    # -- frame plumbing --------------------------------------------------------------------------

    def _bounds(self, boxes_px: NDArray[np.float64], width: int, height: int) -> NDArray[np.int64]:
        """``_pixel_bounds`` memoised by the boxes' bytes (the same boxes recur every step; a new
        layout is validated when first seen). Read-only, so shared."""
        if not (isinstance(boxes_px, np.ndarray) and boxes_px.dtype == np.float64):
            return _pixel_bounds(boxes_px, width, height)
        key = (width, height, boxes_px.shape, boxes_px.tobytes())
        bounds = self._bounds_cache.get(key)
        if bounds is None:
            if len(self._bounds_cache) >= _CELLS_CACHE_SIZE:
                self._bounds_cache.pop(next(iter(self._bounds_cache)))  # the oldest entry
            bounds = self._bounds_cache[key] = _pixel_bounds(boxes_px, width, height)
            bounds.flags.writeable = False
        return bounds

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

    def _power_suffix(self, inv_yn: NDArray[np.float64]) -> NDArray[np.float64]:
        """(H + 1,) sums of inv_yn[v] ** far_weight_power over the rows v' >= v (0 past the last
        row), for the depth weights of the top planes of runs; cached per table."""
        cached = self._suffix_cache
        if cached is not None and cached[0] is inv_yn:
            return cached[1]
        suffix = np.zeros(inv_yn.size + 1)
        suffix[:-1] = np.cumsum((inv_yn**self.config.far_weight_power)[::-1])[::-1]
        self._suffix_cache = (inv_yn, suffix)
        return suffix

    def _frame(self, obs: Observation) -> _FrameData:
        """The per-frame data of ``obs.extras["frame"]``, built once per frame and cached."""
        extras = obs.extras if isinstance(obs.extras, Mapping) else {}
        source = extras.get("frame")
        if isinstance(source, RunFrame):
            cached = self._frame_cache
            if cached is not None and cached.source is source:
                return cached
            if (source.height, source.width) != (obs.camera.height, obs.camera.width):
                raise ValueError(
                    f"the run frame is {source.width} x {source.height} pixels, the camera "
                    f"{obs.camera.width} x {obs.camera.height}"
                )
            self._frame_cache = _FrameData.of_runs(source, len(self.world.objects))
            return self._frame_cache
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
    """Flat indices of the pixels of the objects, grouped by object (empty for a run frame)."""
    runs: RunFrame | None = None
    """The run frame the statistics are summed over (then the pixel arrays above are empty)."""

    @property
    def in_frame(self) -> NDArray[np.int64]:
        """(n_objects,) pixels of each object in the frame."""
        return np.diff(self.pixel_start)

    @classmethod
    def of_runs(cls, runs: RunFrame, n_objects: int) -> _FrameData:
        in_frame = _run_object_pixels(runs.first, runs.end, runs.v0, runs.v1, runs.run_object, n_objects)
        start = np.zeros(n_objects + 1, dtype=np.int64)
        np.cumsum(in_frame, out=start[1:])
        none = np.zeros((0, 0))
        return cls(
            source=runs,
            arrays=(),
            depth_m=none,
            terrain=np.zeros((0, 0), dtype=np.uint8),
            object_id=np.zeros((0, 0), dtype=np.int64),
            width=runs.width,
            present=in_frame > 0,
            pixel_start=start,
            pixel_order=np.zeros(0, dtype=np.int64),
            runs=runs,
        )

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
    next_row: NDArray[np.int64]
    """(H,) the first pixel row after v in another cell row (or H): a run's rows are summed per cell
    row from v to next_row[v]."""

    @classmethod
    def of(cls, bounds: NDArray[np.int64], width: int, height: int) -> _Cells:
        u_edges, v_edges = np.unique(bounds[:, [0, 2]]), np.unique(bounds[:, [1, 3]])
        corners = np.stack(
            [np.searchsorted(u_edges if i % 2 == 0 else v_edges, bounds[:, i]) for i in range(4)], axis=1
        ).reshape(-1, 4)
        row_cell = _cell_index(v_edges, height)
        change = np.flatnonzero(np.diff(row_cell)) + 1  # rows where the cell row changes
        next_row = np.append(change, height)[np.searchsorted(change, np.arange(height), side="right")]
        return cls(
            next_row=next_row.astype(np.int64),
            row_cell=row_cell,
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
    depth, terrain, object_id, named_terrain, slot, n_slots, far_depth_m, power, row_cell, col_cell, shape
):
    """(1 + n_slots, rows, columns) sums per cell of w(d_p) = min(1, d_p / far_depth_m) ** power over
    the pixels of a named terrain class (row 0) and over the other pixels of each named landmark
    (row 1 + its slot; ``slot`` is indexed by object id + 1, -1: not named). A whole power up to 16
    is taken by repeated multiplication (equal to pow up to a few ulp, and ~10x faster)."""
    sums = np.zeros((1 + n_slots, shape[0], shape[1]))
    whole = int(power) if power == np.floor(power) and 0.0 <= power <= 16.0 else -1
    n_objects = slot.size - 1
    height, width = depth.shape
    for v in range(height):
        r = row_cell[v]
        if r < 0:
            continue
        for u in range(width):
            c = col_cell[u]
            if c < 0:
                continue
            if named_terrain[terrain[v, u]]:
                k = 0
            else:
                o = object_id[v, u]
                if not (0 <= o < n_objects) or slot[o + 1] < 0:
                    continue
                k = 1 + slot[o + 1]
            d = np.float64(depth[v, u])
            x = 1.0 if d != d else min(1.0, max(d, 0.0) / far_depth_m)
            if whole < 0:
                sums[k, r, c] += x**power
            else:
                weight = 1.0
                for _ in range(whole):
                    weight *= x
                sums[k, r, c] += weight
    return sums


@numba.njit(cache=True)
def _sector_counts(depth, terrain, top, columns, near_min_m, near_max_m, reach_m):
    """Per sector (columns (S, 2), rows from ``top``): (S, 256) counts of the near-field pixels of
    each class, the same of those no deeper than ``reach_m``, and the least and greatest depth of its
    curb pixels (+inf, -inf if none)."""
    n_sectors = columns.shape[0]
    counts = np.zeros((n_sectors, 256), dtype=np.int64)
    reach = np.zeros((n_sectors, 256), dtype=np.int64)
    curb_min_m = np.full(n_sectors, np.inf)
    curb_max_m = np.full(n_sectors, -np.inf)
    for i in range(n_sectors):
        for v in range(top, depth.shape[0]):
            for u in range(columns[i, 0], columns[i, 1]):
                t = terrain[v, u]
                d: float = np.float64(depth[v, u])
                d = np.inf if d != d else max(d, 0.0)
                if t == SKY or d < near_min_m or d > near_max_m:
                    continue
                counts[i, t] += 1
                if d <= reach_m:
                    reach[i, t] += 1
                if t == _CURB:
                    curb_min_m[i] = min(curb_min_m[i], d)
                    curb_max_m[i] = max(curb_max_m[i], d)
    return counts, reach, curb_min_m, curb_max_m


# -- kernels over runs ------------------------------------------------------------------------------
# The same statistics from a ``RunFrame``: a run's labels are constant and its depth per row follows
# from (drop, depth_face) with the renderer's arithmetic, rounded to float32 as a pixel frame stores
# it, so the counts are those of the pixel kernels exactly; the depth weights of a top plane are
# summed in closed form (equal up to float rounding).


@numba.njit(cache=True, inline="always")
def _run_depth(v, drop, face, yn, inv_yn):
    """Row v's depth in a run, as the pixel frame holds it (float32), in float64."""
    return np.float64(np.float32(run_depth_m(v, drop, face, yn, inv_yn)))


@numba.njit(cache=True, inline="always")
def _top_rows(v0, v1, drop, face, yn):
    """(a, b): the rows of [v0, v1) that see the top plane are [a, b) (yn rises with v: those with
    yn > 0 and drop > yn * face are contiguous); a = b = v1 when there are none."""
    if not drop > 0.0:
        return v1, v1
    if yn[v0] > 0.0 and drop > yn[v1 - 1] * face:
        return v0, v1  # the common case: every row sees the top
    lo, hi = v0, v1  # first row with yn > 0
    while lo < hi:
        mid = (lo + hi) // 2
        if yn[mid] > 0.0:
            hi = mid
        else:
            lo = mid + 1
    a = lo
    lo, hi = a, v1  # first row from a on that no longer sees the top
    while lo < hi:
        mid = (lo + hi) // 2
        if drop > yn[mid] * face:
            lo = mid + 1
        else:
            hi = mid
    if lo == a:
        return v1, v1
    return a, lo


@numba.njit(cache=True, inline="always")
def _first_row_past(lo, hi, limit, strict, drop, face, yn, inv_yn):
    """First row in [lo, hi) of a top plane whose depth is <= limit (< limit if ``strict``), else
    hi: depth falls with v, so a guess from drop / yn[v] = limit (yn is linear in v), moved row by
    row until the exact depths on both sides agree with it."""
    if limit <= 0.0 or yn.size < 2:
        v = lo
    else:
        guess = (drop / limit - yn[0]) / (yn[1] - yn[0])
        v = lo if guess <= lo else (hi if guess >= hi else math.ceil(guess))
    while v > lo and _past(_run_depth(v - 1, drop, face, yn, inv_yn), limit, strict):
        v -= 1
    while v < hi and not _past(_run_depth(v, drop, face, yn, inv_yn), limit, strict):
        v += 1
    return v


@numba.njit(cache=True, inline="always")
def _past(depth, limit, strict):
    return depth < limit if strict else depth <= limit


@numba.njit(cache=True, inline="always")
def _first_below(lo, hi, limit, drop, face, yn, inv_yn):
    """First row in [lo, hi) of a top plane whose depth is <= limit (depth falls with v), else hi."""
    return _first_row_past(lo, hi, limit, False, drop, face, yn, inv_yn)


@numba.njit(cache=True, inline="always")
def _first_under(lo, hi, limit, drop, face, yn, inv_yn):
    """First row in [lo, hi) of a top plane whose depth is < limit, else hi."""
    return _first_row_past(lo, hi, limit, True, drop, face, yn, inv_yn)


@numba.njit(cache=True)
def _run_object_pixels(first, end, v0, v1, run_object, n_objects):
    """(n_objects,) pixels of each object in a run frame."""
    counts = np.zeros(n_objects, dtype=np.int64)
    for u in range(first.size):
        for i in range(first[u], end[u]):
            o = run_object[i]
            if 0 <= o < n_objects:
                counts[o] += v1[i] - v0[i]
    return counts


@numba.njit(cache=True)
def _run_object_cell_counts(first, end, v0, v1, run_object, slot, k, row_cell, col_cell, next_row, shape):
    """``_object_cell_counts`` from runs: (k, rows, columns) pixels of the objects with a ``slot``
    (indexed by object id + 1) in each cell."""
    counts = np.zeros((k, shape[0], shape[1]), dtype=np.int64)
    n_slots = slot.size
    for u in range(first.size):
        c = col_cell[u]
        if c < 0:
            continue
        for i in range(first[u], end[u]):
            o = run_object[i] + 1
            if o <= 0 or o >= n_slots or slot[o] < 0:
                continue
            j = slot[o]
            v = v0[i]
            while v < v1[i]:
                stop = min(next_row[v], v1[i])
                r = row_cell[v]
                if r >= 0:
                    counts[j, r, c] += stop - v
                v = stop
    return counts


@numba.njit(cache=True, inline="always")
def _add_constant(sums, k, c, p, q, value, row_cell, next_row):
    """Add ``value`` per row of [p, q) to the cells of column-cell c, row cell by row cell."""
    v = p
    while v < q:
        end = min(next_row[v], q)
        r = row_cell[v]
        if r >= 0:
            sums[k, r, c] += (end - v) * value
        v = end


@numba.njit(cache=True, inline="always")
def _add_power(sums, k, c, p, q, scale, suffix, row_cell, next_row):
    """Add scale * inv_yn[v] ** power per row of [p, q) (from the suffix sums) to column-cell c."""
    v = p
    while v < q:
        end = min(next_row[v], q)
        r = row_cell[v]
        if r >= 0:
            sums[k, r, c] += scale * (suffix[v] - suffix[end])
        v = end


@numba.njit(cache=True, inline="always")
def _weight(d, far_depth_m, power, whole):
    """w(d) = min(1, d / far_depth_m) ** power (a whole power >= 0 by repeated multiplication)."""
    x = min(1.0, max(d, 0.0) / far_depth_m)
    if whole < 0:
        return x**power
    return _whole_power(x, whole)


@numba.njit(cache=True, inline="always")
def _whole_power(x, whole):
    result = 1.0
    for _ in range(whole):
        result *= x
    return result


@numba.njit(cache=True)
def _run_named_weight_cells(
    first,
    end,
    v0,
    v1,
    run_terrain,
    run_object,
    depth_face,
    drop,
    yn,
    inv_yn,
    suffix,
    named_terrain,
    slot,
    n_slots,
    far_depth_m,
    power,
    row_cell,
    col_cell,
    next_row,
    shape,
):
    """``_named_weight_cells`` from runs. Face rows weigh w(depth_face) each; the top-plane rows
    nearer than far_depth_m weigh (drop * inv_yn[v] / far_depth_m) ** power, summed from the suffix
    sums of inv_yn ** power; those farther weigh 1."""
    sums = np.zeros((1 + n_slots, shape[0], shape[1]))
    whole = int(power) if power == np.floor(power) and 0.0 <= power <= 16.0 else -1
    n_objects = slot.size - 1
    for u in range(first.size):
        c = col_cell[u]
        if c < 0:
            continue
        for i in range(first[u], end[u]):
            if named_terrain[run_terrain[i]]:
                k = 0
            else:
                o = run_object[i]
                if not (0 <= o < n_objects) or slot[o + 1] < 0:
                    continue
                k = 1 + slot[o + 1]
            face = depth_face[i]
            d_face = np.float64(np.float32(face))
            if d_face >= far_depth_m:  # every row is at least as deep as the face: weight 1
                _add_constant(sums, k, c, v0[i], v1[i], 1.0, row_cell, next_row)
                continue
            a, b = _top_rows(v0[i], v1[i], drop[i], face, yn)
            if a > v0[i] or b < v1[i]:  # rows on the front face
                face_weight = _weight(d_face, far_depth_m, power, whole)
                _add_constant(sums, k, c, v0[i], a, face_weight, row_cell, next_row)
                _add_constant(sums, k, c, b, v1[i], face_weight, row_cell, next_row)
            if a < b:
                # the top's rows as deep as far_depth_m or deeper (weight 1) come first
                if _run_depth(a, drop[i], face, yn, inv_yn) < far_depth_m:
                    near = a
                elif _run_depth(b - 1, drop[i], face, yn, inv_yn) >= far_depth_m:
                    near = b
                else:
                    near = _first_under(a, b, far_depth_m, drop[i], face, yn, inv_yn)
                if near > a:
                    _add_constant(sums, k, c, a, near, 1.0, row_cell, next_row)
                if near < b:
                    ratio = drop[i] / far_depth_m  # may exceed 1: not clamped, unlike a weight
                    scale = _whole_power(ratio, whole) if whole >= 0 else ratio**power
                    _add_power(sums, k, c, near, b, scale, suffix, row_cell, next_row)
    return sums


@numba.njit(cache=True)
def _run_sector_counts(
    first,
    end,
    v0,
    v1,
    run_terrain,
    depth_face,
    drop,
    yn,
    inv_yn,
    top,
    columns,
    near_min_m,
    near_max_m,
    reach_m,
):
    """``_sector_counts`` from runs, exactly: a face segment's rows share one depth, a top plane's
    depth falls with v, so the rows in the depth band are an interval (``_first_row_past``)."""
    n_sectors = columns.shape[0]
    counts = np.zeros((n_sectors, 256), dtype=np.int64)
    reach = np.zeros((n_sectors, 256), dtype=np.int64)
    curb_min_m = np.full(n_sectors, np.inf)
    curb_max_m = np.full(n_sectors, -np.inf)
    for s in range(n_sectors):
        for u in range(columns[s, 0], columns[s, 1]):
            for i in range(first[u], end[u]):
                lo = max(v0[i], top)
                hi = v1[i]
                if lo >= hi:
                    continue
                face = depth_face[i]
                d_face = np.float64(np.float32(face))
                if d_face > near_max_m:
                    continue  # every row of a run is at least as deep as its face: beyond the band
                t = run_terrain[i]
                a, b = _top_rows(v0[i], hi, drop[i], face, yn)
                if near_min_m <= d_face <= near_max_m:
                    n_face = max(0, min(a, hi) - lo) + max(0, hi - max(b, lo))
                    if n_face > 0:
                        counts[s, t] += n_face
                        if d_face <= reach_m:
                            reach[s, t] += n_face
                        if t == _CURB:
                            curb_min_m[s] = min(curb_min_m[s], d_face)
                            curb_max_m[s] = max(curb_max_m[s], d_face)
                p, q = max(a, lo), b
                if p >= q:
                    continue
                deepest = _run_depth(p, drop[i], face, yn, inv_yn)  # depth falls with v
                shallowest = _run_depth(q - 1, drop[i], face, yn, inv_yn)
                band_lo = (
                    p if deepest <= near_max_m else _first_below(p, q, near_max_m, drop[i], face, yn, inv_yn)
                )
                if shallowest >= near_min_m:
                    band_hi = q
                else:
                    band_hi = _first_under(band_lo, q, near_min_m, drop[i], face, yn, inv_yn)
                if band_lo >= band_hi:
                    continue
                counts[s, t] += band_hi - band_lo
                if deepest <= reach_m:
                    in_reach = band_lo
                elif shallowest > reach_m:
                    in_reach = band_hi
                else:
                    in_reach = _first_below(band_lo, band_hi, reach_m, drop[i], face, yn, inv_yn)
                reach[s, t] += band_hi - in_reach
                if t == _CURB:
                    nearest = _run_depth(band_hi - 1, drop[i], face, yn, inv_yn)
                    curb_min_m[s] = min(curb_min_m[s], nearest)
                    curb_max_m[s] = max(curb_max_m[s], _run_depth(band_lo, drop[i], face, yn, inv_yn))
    return counts, reach, curb_min_m, curb_max_m
