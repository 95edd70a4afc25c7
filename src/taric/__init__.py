"""TARIC: traversability-aware outdoor vision-language navigation with a world-aligned 3D cue memory.

``from taric import TaricNavigator`` — feed RGB + camera + pose, get a heading each step.
"""

from taric.config import CueConfig, MemoryConfig, TaricConfig, TraversabilityConfig
from taric.geometry import PinholeCamera
from taric.memory import ParticleCueMemory
from taric.navigator import NavigatorStats, PerceptionResult, TaricNavigator
from taric.perception.base import Perception
from taric.traversability import TraversabilityProfile
from taric.types import Guidance, Observation, Phrases

__version__ = "0.1.0"

__all__ = [
    "CueConfig",
    "Guidance",
    "MemoryConfig",
    "NavigatorStats",
    "Observation",
    "ParticleCueMemory",
    "Perception",
    "PerceptionResult",
    "Phrases",
    "PinholeCamera",
    "TaricConfig",
    "TaricNavigator",
    "TraversabilityConfig",
    "TraversabilityProfile",
    "__version__",
]
