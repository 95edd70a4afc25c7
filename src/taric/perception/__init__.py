"""Perception: the interface every model implements, and its backends.

``from taric.perception import OpenAIPerception, QwenLocalPerception`` imports a backend (and its
client library) only when it is asked for.
"""

from __future__ import annotations

import importlib
from typing import Any

from taric.perception.base import Observation, Perception, Phrases

__all__ = ["Observation", "OpenAIPerception", "Perception", "Phrases", "QwenLocalPerception", "VLMPerception"]

_LAZY = {
    "OpenAIPerception": "taric.perception.openai_backend",
    "QwenLocalPerception": "taric.perception.qwen_local",
    "VLMPerception": "taric.perception.vlm",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'taric.perception' has no attribute {name!r}")
