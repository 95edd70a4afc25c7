"""Perception: the interface every model implements, and its backends."""

from taric.perception.base import Observation, Perception, Phrases

__all__ = ["Observation", "Perception", "Phrases"]
