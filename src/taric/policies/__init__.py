"""Every benchmark method behind one ``Policy`` interface, by its command-line name.

``make_policy(name, perception, platform=..., rng=...)`` builds a method for one episode.
TARIC and its ablations are ``TaricNavigator`` with the core config's switches
(``taric.policies.taric``); the ``*-style`` and ``*-native`` baselines are mechanism
re-implementations of the paper's baselines on the same perception, not the original models
(``taric.policies.baselines``).
The ``REFERENCES`` bound the task with the ground truth (``taric.policies.reference``):
``oracle-route`` follows the true route, ``taric-oracle-exploration`` is TARIC with the true route
direction as its exploration bearing. Only they are given the world and the goal
(``make_policy(..., world=, goal_index=)``); every other method refuses them, so no ground truth
reaches a method.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from taric.config import ADDITIONS, TaricConfig
from taric.perception.base import Perception
from taric.policies.base import Policy, PolicyStats, parse_phrases
from taric.policies.baselines import (
    EzRealNativePolicy,
    EzRealStylePolicy,
    GenieStylePolicy,
    NaviLLMStylePolicy,
    NoMaDNativePolicy,
    NoMaDStylePolicy,
    StreamVLNStylePolicy,
)
from taric.policies.taric import TaricPolicy

if TYPE_CHECKING:
    from taric.sim.world import World

__all__ = [
    "BASELINES",
    "METHODS",
    "REFERENCES",
    "TARIC_ABLATIONS",
    "VARIANTS",
    "Policy",
    "PolicyStats",
    "make_policy",
    "parse_phrases",
]

TARIC_ABLATIONS: dict[str, str] = {
    "taric": "full",
    "taric-paper": "paper_bootstrap",
    "taric-no-cue-extraction": "no_cue_extraction",
    "taric-2d-memory": "2d_memory",
    "taric-no-grounding": "no_grounding",
}
"""TARIC's methods and the ``TaricConfig.ablation`` name each one runs."""

BASELINES: dict[str, type[Policy]] = {
    "navillm-style": NaviLLMStylePolicy,
    "streamvln-style": StreamVLNStylePolicy,
    "ezreal-style": EzRealStylePolicy,
    "ezreal-native": EzRealNativePolicy,
    "genie-style": GenieStylePolicy,
    "nomad-style": NoMaDStylePolicy,
    "nomad-native": NoMaDNativePolicy,
}
"""The baselines' mechanism re-implementations by name, in table order; ``*-native`` is the
released system's own mechanism where the ``*-style`` version lends it TARIC's modules
(``taric.policies.baselines``)."""

_ADDITION_NAMES = {
    "evidence_floor": "floor",
    "consistency": "consistency",
    "near_field": "near-field",
    "progress": "progress",
    "drift_aware": "drift-aware",
}
"""The command-line name of each addition (``taric.config.ADDITIONS``)."""

VARIANTS: dict[str, str] = {
    **{
        f"{base}+{_ADDITION_NAMES[name]}": f"{prefix}_plus_{name}"
        for base, prefix in (("taric-paper", "paper"), ("taric", "full"))
        for name in ADDITIONS
    },
    "taric-paper+all": "paper_plus_all",
    "taric+all": "all_additions",
    "taric-no-additions": "no_additions",
}
"""TARIC with its additions beyond the paper (``taric.config.ADDITIONS``): ``taric-paper+<addition>``
the paper's method with one addition, ``taric+<addition>`` the project's with one, ``+all`` with
every one, and ``taric-no-additions`` the project's with none (without the evidence floor that
``taric`` has on by default: the floor's confirmation on the full protocol); the
``TaricConfig.ablation`` each runs. Since the floor became the default, ``taric+floor`` is the same
config as ``taric``; it stays for the runs archived before (``docs/results/taric-beyond-*``).
Valid for ``taric benchmark --methods`` (the "beyond the paper" table), not in ``METHODS``, so that
the default protocol stays the paper's."""

REFERENCES: tuple[str, ...] = ("oracle-route", "taric-oracle-exploration")
"""The reference methods, which use the ground truth (``taric.policies.reference``), in table order."""

METHODS: tuple[str, ...] = (*TARIC_ABLATIONS, *BASELINES, *REFERENCES)
"""Every method name: TARIC and its ablations, the baselines (the paper's tables), then the
references (so that a benchmark runs them by default)."""


def make_policy(
    name: str,
    perception: Perception,
    *,
    platform: str,
    rng: np.random.Generator,
    world: World | None = None,
    goal_index: int | None = None,
) -> Policy:
    """The method ``name`` (of ``METHODS`` or ``VARIANTS``) for ``platform`` ("scout_mini" or "go1",
    which sets tau_trav through ``TaricConfig.for_platform``), asking ``perception`` and drawing
    only from ``rng``.

    Every method gets the same platform config; TARIC's variants change only their ablation switch,
    and the baselines use its cue, sector and grounding settings (``taric.policies.baselines``).
    ``world`` and ``goal_index`` (the episode's world and goal object) are the ground truth: a
    reference (``REFERENCES``) needs both, every other method refuses them (ValueError either way).
    """
    if not isinstance(name, str):
        raise TypeError(f"method name must be a str, actual type: {type(name).__name__}")
    if name not in METHODS and name not in VARIANTS:
        raise ValueError(f"unknown method {name!r}; valid methods: {', '.join((*METHODS, *VARIANTS))}")
    config = TaricConfig.for_platform(platform)
    if name in REFERENCES:
        if world is None or goal_index is None:
            raise ValueError(
                f"{name} is a reference that uses the ground truth: make_policy needs the episode's "
                "world= and goal_index= for it"
            )
        from taric.policies.reference import make_reference  # scikit-image only when asked for

        return make_reference(
            name, config, perception, rng, world=world, goal_index=goal_index, platform=platform
        )
    if world is not None or goal_index is not None:
        raise ValueError(
            f"{name} is not a reference: it must not be given the ground truth (world, goal_index)"
        )
    if name in TARIC_ABLATIONS:
        return TaricPolicy(name, config.ablation(TARIC_ABLATIONS[name]), perception, rng)
    if name in VARIANTS:
        return TaricPolicy(name, config.ablation(VARIANTS[name]), perception, rng)
    return BASELINES[name](name, config, perception, rng)
