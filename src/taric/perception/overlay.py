"""Images sent to a VLM: numbered grid and sector overlays (strategy "overlay"), crops ("crops").

All functions take an (H, W, 3) uint8 RGB array and return Pillow images, downscaled so that their
longer side is at most ``max_side_px``.
"""

from __future__ import annotations

import base64
import io

import numpy as np
from numpy.typing import NDArray
from PIL import Image, ImageDraw, ImageFont

__all__ = ["crop", "data_url", "draw_numbered_boxes", "fit"]

_LINE = (255, 255, 0)
_TEXT = (255, 255, 255)
_SHADOW = (0, 0, 0)


def fit(image: Image.Image, max_side_px: int) -> Image.Image:
    """Downscale (never upscale) so that the longer side is at most ``max_side_px``."""
    scale = max_side_px / max(image.size)
    if scale >= 1.0:
        return image
    size = (max(1, round(image.width * scale)), max(1, round(image.height * scale)))
    return image.resize(size, Image.Resampling.BILINEAR)


def _font(size_px: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    return ImageFont.load_default(size=max(8, size_px))


def draw_numbered_boxes(
    rgb: NDArray[np.uint8],
    boxes_px: NDArray[np.float64],
    max_side_px: int,
    region_px: NDArray[np.float64] | None = None,
) -> Image.Image:
    """The image (or ``region_px`` of it) with each box outlined and numbered 1..N at its centre."""
    boxes = np.asarray(boxes_px, dtype=np.float64).reshape(-1, 4)
    image = Image.fromarray(np.ascontiguousarray(rgb))
    offset = np.zeros(2)
    if region_px is not None:
        u0, v0, u1, v1 = np.round(region_px).astype(int)
        image = image.crop((u0, v0, u1, v1))
        offset = np.array([u0, v0], dtype=np.float64)
    scale = min(1.0, max_side_px / max(image.size))
    image = fit(image, max_side_px)
    draw = ImageDraw.Draw(image)
    widths = (boxes[:, 2] - boxes[:, 0]) * scale
    font = _font(int(min(widths.min(), ((boxes[:, 3] - boxes[:, 1]) * scale).min()) * 0.45))
    for number, box in enumerate(boxes, start=1):
        u0, v0 = (box[:2] - offset) * scale
        u1, v1 = (box[2:] - offset) * scale
        draw.rectangle((u0, v0, u1 - 1, v1 - 1), outline=_LINE, width=1)
        centre = ((u0 + u1) / 2.0, (v0 + v1) / 2.0)
        draw.text((centre[0] + 1, centre[1] + 1), str(number), fill=_SHADOW, font=font, anchor="mm")
        draw.text(centre, str(number), fill=_TEXT, font=font, anchor="mm")
    return image


def crop(rgb: NDArray[np.uint8], box_px: NDArray[np.float64], max_side_px: int) -> Image.Image:
    """One box of the image as its own picture (at least 1 x 1 pixel)."""
    height, width = rgb.shape[:2]
    u0, v0, u1, v1 = np.round(np.asarray(box_px, dtype=np.float64)).astype(int)
    u0, v0 = min(max(u0, 0), width - 1), min(max(v0, 0), height - 1)
    u1, v1 = max(min(u1, width), u0 + 1), max(min(v1, height), v0 + 1)
    return fit(Image.fromarray(np.ascontiguousarray(rgb[v0:v1, u0:u1])), max_side_px)


def data_url(image: Image.Image, image_format: str = "PNG") -> str:
    """A base64 ``data:`` URL of the image, as the OpenAI chat API takes images."""
    buffer = io.BytesIO()
    image.convert("RGB").save(buffer, format=image_format)
    encoded = base64.b64encode(buffer.getvalue()).decode("ascii")
    return f"data:image/{image_format.lower()};base64,{encoded}"
