"""Visualization: annotated perception images (Pillow); Rerun recordings come with the [viz] extra."""

from taric.viz.annotate import annotate_perception

__all__ = ["annotate_perception"]
