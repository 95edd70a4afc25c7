"""TARIC and its ablations as policies: ``TaricNavigator`` with the config the method names.

``taric`` is the full system with the project's defaults (robust memory bootstrap, fine focus
pixel, the gate's evidence floor); ``taric-paper`` the paper's method (its exact memory bootstrap,
every addition beyond the paper off: ``TaricConfig.ablation("paper_bootstrap")``); the
``VARIANTS`` of ``taric.policies`` either of them with additions beyond the paper switched on or
off (``taric.config.ADDITIONS``);
``taric-no-cue-extraction``, ``taric-2d-memory`` and ``taric-no-grounding`` the paper's ablations
through the core config switches (``TaricConfig.ablation``). The navigator is the reference
implementation; this class only adapts it to the ``Policy`` interface.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
from numpy.typing import NDArray

from taric.geometry import PinholeCamera
from taric.navigator import TaricNavigator
from taric.policies.base import Policy, PolicyStats
from taric.reading import PerceptionResult
from taric.types import Guidance, Phrases

__all__ = ["TaricPolicy"]


class TaricPolicy(Policy):
    """``TaricNavigator`` behind the ``Policy`` interface (config: the method's ablation)."""

    _navigator: TaricNavigator | None = None

    def _on_camera(self, camera: PinholeCamera) -> None:
        self._navigator = TaricNavigator(self.config, self.perception, camera, self.rng)
        assert self.phrases is not None  # the camera comes with an observation, after reset()
        self._navigator.reset(self.phrases)

    def _on_reset(self) -> None:
        if self._navigator is not None:
            assert self.phrases is not None  # reset() set them before this hook
            self._navigator.reset(self.phrases)

    def _frame_phrases(self) -> Phrases:
        """The navigator's (the current clause under instruction progress)."""
        assert self._navigator is not None  # the camera, so the navigator, is known by now
        return self._navigator.frame_phrases

    def update(self, result: PerceptionResult) -> Guidance:
        """``TaricNavigator.update``: cues -> traversability -> 3D memory -> guidance."""
        self._check_result(result)
        assert self._navigator is not None  # _check_result raised unless the camera, so it, is known
        return self._navigator.update(result)

    def guide(self, world_from_base: NDArray[np.float64]) -> Guidance:
        """``TaricNavigator.guide``: goal cue, else memory cone readout, else exploration."""
        if self._navigator is None:
            raise RuntimeError("guide() needs at least one update(); call act() or update() first")
        return self._navigator.guide(world_from_base)

    @property
    def stats(self) -> PolicyStats:
        """The navigator's counters (a snapshot), with this episode's instruction parse failure."""
        failures: Counter[str] = Counter()
        if self._parse_failed:
            failures["parse"] += 1
        nav = self._navigator
        if nav is None:
            return PolicyStats(failures=failures)
        return PolicyStats(
            steps=nav.stats.steps,
            visible_steps=nav.stats.visible_steps,
            failures=failures + nav.stats.failures,
            modes=Counter(nav.stats.modes),
            stale_views=nav.stats.stale_views,
            memory_releases=nav.stats.memory_releases,
        )
