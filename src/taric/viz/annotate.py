"""An annotated picture of one perception step, in the style of the paper's figures.

Exploration tiles are dashed (the top-K in cyan with their scores), the goal region's coarse tiles
solid with their fused scores (green when the gate passed), the focus pixel o_t a cross, and the
near-field sectors a colour band at the bottom, red = traversable, yellow = not (paper Fig. 3).
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from taric.config import TaricConfig
from taric.cues import exploration_cue, fuse_pyramid, peakedness, pyramid_boxes
from taric.navigator import PerceptionResult
from taric.traversability import sector_columns_px
from taric.types import Guidance

__all__ = ["annotate_perception"]

_CYAN, _GREY, _GREEN, _WHITE = (0, 220, 255), (170, 170, 170), (40, 220, 60), (255, 255, 255)


def _dashed_rectangle(draw: ImageDraw.ImageDraw, box, colour, width: int = 2, dash: int = 8) -> None:
    u0, v0, u1, v1 = box
    for start, end in (
        ((u0, v0), (u1, v0)),
        ((u1, v0), (u1, v1)),
        ((u1, v1), (u0, v1)),
        ((u0, v1), (u0, v0)),
    ):
        length = max(abs(end[0] - start[0]), abs(end[1] - start[1]))
        for t in np.arange(0.0, length, 2 * dash):
            a, b = t / length, min(t + dash, length) / length
            draw.line(
                [
                    (start[0] + a * (end[0] - start[0]), start[1] + a * (end[1] - start[1])),
                    (start[0] + b * (end[0] - start[0]), start[1] + b * (end[1] - start[1])),
                ],
                fill=colour,
                width=width,
            )


def annotate_perception(result: PerceptionResult, guidance: Guidance, config: TaricConfig) -> Image.Image:
    """The frame of ``result`` with its exploration tiles, goal tiles, focus pixel and sectors drawn."""
    image = Image.fromarray(np.ascontiguousarray(result.obs.rgb)).convert("RGB")
    draw = ImageDraw.Draw(image, "RGBA")
    font = ImageFont.load_default(size=max(10, image.height // 32))
    # a sized font is a FreeType one (Pillow's wheels carry FreeType; without it this is a bitmap font)
    assert isinstance(font, ImageFont.FreeTypeFont)
    if result.exploration_scores is not None and result.exploration_boxes is not None:
        top = set(
            exploration_cue(
                result.exploration_scores, result.exploration_boxes, config.cues.top_k
            ).top_indices
        )
        for index, (box, score) in enumerate(
            zip(result.exploration_boxes, result.exploration_scores, strict=True)
        ):
            colour = _CYAN if index in top else _GREY
            _dashed_rectangle(draw, box, colour)
            bottom = result.obs.camera.height * 0.9 - font.size - 6
            draw.text((box[0] + 4, bottom), f"{score:.2f}", fill=colour, font=font)
    if result.pyramid_scores is not None:
        fused = fuse_pyramid(*result.pyramid_scores).ravel()
        best = int(np.argmax(fused))
        coarse_boxes = pyramid_boxes(result.region)[0]
        for index, (box, score) in enumerate(zip(coarse_boxes, fused, strict=True)):
            colour = _GREEN if index == best and guidance.visible else _WHITE
            draw.rectangle(tuple(box), outline=colour, width=3 if index == best else 1)
            draw.text((box[2] - 4, box[1] + 4), f"{score:.2f}", fill=colour, font=font, anchor="ra")
        ratio = peakedness(fused, config.cues.eps)
        label = f"r = {ratio:.2f} ({'visible' if guidance.visible else 'not visible'})"
        above_scores = result.obs.camera.height * 0.9 - 2 * (font.size + 6)
        draw.text((result.region[0] + 4, above_scores), label, fill=_WHITE, font=font)
    if guidance.focus_px is not None:
        u, v = guidance.focus_px
        size = max(6, image.height // 40)
        draw.line([(u - size, v), (u + size, v)], fill=_GREEN, width=3)
        draw.line([(u, v - size), (u, v + size)], fill=_GREEN, width=3)
    _draw_sectors(draw, result, guidance, font)
    return image


def _draw_sectors(draw: ImageDraw.ImageDraw, result: PerceptionResult, guidance: Guidance, font) -> None:
    camera = result.obs.camera
    band_top = camera.height * 0.9
    columns = sector_columns_px(camera, len(guidance.traversable))
    scores = result.sector_scores
    for i, (u0, u1) in enumerate(columns):
        score = float(scores[i]) if scores is not None else 0.0
        colour = (255, int(255 * (1.0 - score)), 0, 150) if guidance.traversable[i] else (255, 230, 0, 150)
        draw.rectangle((u0, band_top, u1 - 1, camera.height - 1), fill=colour, outline=(0, 0, 0, 200))
        text = "-" if scores is None else f"{score:.1f}"
        draw.text(((u0 + u1) / 2.0, band_top + 2), text, fill=(0, 0, 0, 255), font=font, anchor="ma")
