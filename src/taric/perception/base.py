"""The one seam between the navigator and any model: the ``Perception`` interface.

The simulator's sim-grounded perception and every VLM backend implement it, so a benchmark or a
robot can swap models without touching anything else. Contract for implementers:

* every score is a float in [0, 1], one per box or sector, in the order asked for;
* a scoring method returns None for "no evidence this step" (the model failed or its reply was
  unusable); it may also raise any exception (a timeout, an HTTP error): the navigator catches it,
  treats the step as "no evidence", counts it, and keeps navigating;
* methods must not keep references to ``obs.rgb`` beyond the call unless they copy it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import NDArray

from taric.cues import pyramid_boxes
from taric.types import Observation, Phrases

__all__ = ["Observation", "Perception", "Phrases"]


class Perception(ABC):
    """A model that decomposes instructions and scores image tiles and heading sectors."""

    reads_rgb: bool = True
    """Whether scoring reads ``obs.rgb``; a simulator may skip rendering colour for a backend that
    does not (``SimPerception`` reads the frame's labels in ``obs.extras``)."""

    @abstractmethod
    def parse_instruction(self, instruction: str) -> Phrases:
        """Split the instruction x into the goal phrase x_g and the exploration phrase x_e."""

    @abstractmethod
    def score_tiles(
        self, obs: Observation, boxes_px: NDArray[np.float64], phrase: str
    ) -> NDArray[np.float64] | None:
        """Relevance of each box (N, 4) = (u0, v0, u1, v1) in pixels to ``phrase``; (N,) in [0, 1]."""

    @abstractmethod
    def score_sectors(self, obs: Observation, n_sectors: int) -> NDArray[np.float64] | None:
        """Near-field traversability of each heading sector, index 0 leftmost; (n_sectors,) in [0, 1].

        Sector geometry: ``taric.traversability.sector_columns_px(obs.camera, n_sectors)``.
        """

    def score_pyramid(
        self, obs: Observation, region_px: NDArray[np.float64], phrase: str
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None:
        """Raw EzReal pyramid scores (6,), (24,), (96,) of the 2x3, 4x6 and 8x12 grids over ``region_px``.

        The default asks ``score_tiles`` once for all 126 boxes (coarse, then mid, then fine,
        each row-major); a backend that can score a grid more cheaply (one overlay image per
        level, say) overrides it.
        """
        levels = pyramid_boxes(region_px)
        reply = self.score_tiles(obs, np.concatenate(levels), phrase)
        if reply is None:
            return None
        scores = np.asarray(reply, dtype=np.float64)
        sizes = np.cumsum([len(level) for level in levels])[:-1]
        coarse, mid, fine = np.split(scores, sizes)
        return coarse, mid, fine
