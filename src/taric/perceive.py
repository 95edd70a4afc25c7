"""One perception step of a model on an image file: what ``taric perceive`` runs.

The image is taken as the view of a level camera at the world origin with the given horizontal
field of view; the navigator runs its real ``perceive`` + ``update`` on it, so the printed
visibility, focus pixel and traversable sectors are exactly what navigation would use.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from taric.config import TaricConfig
from taric.geometry import PinholeCamera, forward_camera_pose
from taric.navigator import PerceptionResult, TaricNavigator
from taric.perception.base import Perception
from taric.types import Guidance, Observation, Phrases
from taric.viz.annotate import annotate_perception

__all__ = ["PerceiveReport", "perceive_image"]


@dataclass(frozen=True, kw_only=True, eq=False)
class PerceiveReport:
    """What one perception step saw, and where its files went."""

    phrases: Phrases
    result: PerceptionResult
    guidance: Guidance
    image_path: Path
    json_path: Path
    stats: dict

    def as_dict(self) -> dict:
        def listed(values):
            return None if values is None else [round(float(v), 4) for v in np.ravel(values)]

        pyramid = self.result.pyramid_scores
        return {
            "goal_phrase": self.phrases.goal,
            "exploration_phrase": self.phrases.exploration,
            "exploration_scores": listed(self.result.exploration_scores),
            "goal_region_px": listed(self.result.region),
            "pyramid_scores": None
            if pyramid is None
            else {k: listed(v) for k, v in zip(("coarse", "mid", "fine"), pyramid, strict=True)},
            "visible": self.guidance.visible,
            "focus_px": listed(self.guidance.focus_px),
            "sector_scores": listed(self.result.sector_scores),
            "traversable": [bool(t) for t in self.guidance.traversable],
            "mode": self.guidance.mode,
            "bearing_deg": None
            if self.guidance.bearing_rad is None
            else math.degrees(self.guidance.bearing_rad),
            "heading_deg": None
            if self.guidance.heading_rad is None
            else math.degrees(self.guidance.heading_rad),
            "failures": list(self.result.failures),
            "stats": self.stats,
        }

    def summary(self) -> str:
        data = self.as_dict()
        lines = [
            f"goal phrase:        {data['goal_phrase']}",
            f"exploration phrase: {data['exploration_phrase']}",
            f"exploration scores: {data['exploration_scores']}",
            f"goal visible:       {data['visible']}  focus px: {data['focus_px']}",
            f"sector scores:      {data['sector_scores']}",
            f"traversable:        {''.join('1' if t else '0' for t in data['traversable'])}",
            f"heading:            {data['heading_deg']} deg ({data['mode']})",
            f"failures:           {data['failures'] or 'none'}",
            f"wrote {self.image_path} and {self.json_path}",
        ]
        return "\n".join(lines)


def perceive_image(
    image_path: str | Path,
    instruction: str,
    perception: Perception,
    *,
    out_dir: str | Path,
    hfov_deg: float = 90.0,
    config: TaricConfig | None = None,
) -> PerceiveReport:
    """Run one navigator perception step on an image file and write an annotated PNG and a JSON."""
    path = Path(image_path)
    if not path.is_file():
        raise ValueError(f"image not found: {path}")
    rgb = np.asarray(Image.open(path).convert("RGB"), dtype=np.uint8)
    camera = PinholeCamera.from_hfov(rgb.shape[1], rgb.shape[0], math.radians(hfov_deg))
    config = config or TaricConfig()
    navigator = TaricNavigator(config, perception, camera, np.random.default_rng(0))
    phrases = navigator.reset(instruction)
    world_from_cam = forward_camera_pose(np.eye(4), 1.0)
    obs = Observation(
        rgb=rgb, stamp_s=0.0, camera=camera, world_from_cam=world_from_cam, world_from_base=np.eye(4)
    )
    result = navigator.perceive(obs)
    guidance = navigator.update(result)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    image_out, json_out = out / "perception.png", out / "perception.json"
    annotate_perception(result, guidance, config).save(image_out)
    stats = perception.stats.as_dict() if hasattr(perception, "stats") else {}
    report = PerceiveReport(
        phrases=phrases,
        result=result,
        guidance=guidance,
        image_path=image_out,
        json_path=json_out,
        stats=stats,
    )
    json_out.write_text(json.dumps(report.as_dict(), indent=2))
    return report
