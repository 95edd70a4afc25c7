"""Which real VLM to run, as a value: ``VLMSpec``, and the factory ``make_perception(spec)``.

Every entry point that runs a real model (the ``taric`` commands, the benchmark's workers, the bag
replay, the ROS 2 node) builds a ``VLMSpec`` and calls ``make_perception``; a bad spec is a
``ValueError`` naming the field, raised when the spec is made, before any model is loaded or any
server is called. ``add_vlm_flags`` and ``vlm_spec_from_args`` are the command-line flags of a spec,
shared by every command that takes them.

Backends: ``"openai"``, any OpenAI-compatible server (vLLM, SGLang, Ollama, LM Studio, OpenAI
itself; ``base_url`` required), ``OpenAIPerception``; ``"qwen"``, a local Qwen-VL model via
transformers (extra ``[hf]``), ``QwenLocalPerception``.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from typing import Literal

from taric.perception.base import Perception

__all__ = ["BACKENDS", "STRATEGIES", "VLMSpec", "add_vlm_flags", "make_perception", "vlm_spec_from_args"]

BACKENDS = ("openai", "qwen")
STRATEGIES = ("overlay", "crops")


@dataclass(frozen=True, kw_only=True)
class VLMSpec:
    """A real VLM backend and how to call it; validated on construction (``ValueError``)."""

    backend: str
    """``"openai"`` (an OpenAI-compatible server) or ``"qwen"`` (a local Qwen-VL via transformers)."""
    model: str
    """The served model name (openai) or a hub id / local path (qwen)."""
    base_url: str | None = None
    """The server's URL, e.g. ``http://localhost:8000/v1`` (openai; required there)."""
    api_key: str | None = field(default=None, repr=False, compare=False)
    """The API key (openai; None: ``$OPENAI_API_KEY``, or none for a local server). Never recorded."""
    timeout_s: float = 30.0
    """Seconds per model call (openai)."""
    max_retries: int = 2
    """Retries with backoff per call (openai)."""
    strategy: Literal["overlay", "crops"] = "overlay"
    """``"overlay"``: a numbered grid on one image per question (3 calls a step); ``"crops"``: one
    image per tile (``taric.perception.vlm.VLMConfig.strategy``)."""
    device: str = "cpu"
    """The torch device (qwen)."""
    dtype: str = "auto"
    """The torch dtype (qwen): auto, float32, bfloat16, float16."""

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {list(BACKENDS)}, actual value: {self.backend!r}")
        if not isinstance(self.model, str) or not self.model.strip():
            raise ValueError(f"model must be a non-empty str (--model), actual value: {self.model!r}")
        if self.backend == "openai" and not self.base_url:
            raise ValueError("base_url must be set for the openai backend (--base-url)")
        timeout = self.timeout_s
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not math.isfinite(timeout):
            raise ValueError(f"timeout_s must be a finite number > 0, actual value: {timeout!r}")
        if timeout <= 0:
            raise ValueError(f"timeout_s must be a finite number > 0, actual value: {timeout!r}")
        retries = self.max_retries
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ValueError(f"max_retries must be an int >= 0, actual value: {retries!r}")
        if self.strategy not in STRATEGIES:
            raise ValueError(f"strategy must be one of {list(STRATEGIES)}, actual value: {self.strategy!r}")

    def options(self) -> dict[str, object]:
        """The fields without the API key, for run records."""
        return {
            "backend": self.backend,
            "model": self.model,
            "base_url": self.base_url,
            "timeout_s": float(self.timeout_s),
            "max_retries": self.max_retries,
            "strategy": self.strategy,
            "device": self.device,
            "dtype": self.dtype,
        }


def make_perception(spec: VLMSpec) -> Perception:
    """The ``Perception`` backend ``spec`` asks for (its client library imported only now)."""
    if not isinstance(spec, VLMSpec):
        raise TypeError(f"spec must be a VLMSpec, actual type: {type(spec).__name__}")
    from taric.perception.vlm import VLMConfig

    config = VLMConfig(strategy=spec.strategy)
    if spec.backend == "openai":
        from taric.perception.openai_backend import OpenAIPerception

        assert spec.base_url is not None  # __post_init__ requires it for the openai backend
        return OpenAIPerception(
            base_url=spec.base_url,
            model=spec.model,
            api_key=spec.api_key,
            timeout=float(spec.timeout_s),
            max_retries=spec.max_retries,
            config=config,
        )
    from taric.perception.qwen_local import QwenLocalPerception

    return QwenLocalPerception(spec.model, device=spec.device, dtype=spec.dtype, config=config)


def add_vlm_flags(parser: argparse.ArgumentParser, required: bool = False) -> None:
    """The ``--vlm`` flags of a ``VLMSpec``, shared by every command that can run a real model."""
    group = parser.add_argument_group("VLM backend")
    group.add_argument(
        "--vlm",
        choices=BACKENDS,
        required=required,
        help="openai: any OpenAI-compatible server; qwen: a local Qwen-VL via transformers",
    )
    group.add_argument(
        "--base-url",
        help="server URL, e.g. http://localhost:8000/v1 (vLLM), http://localhost:11434/v1 (Ollama)",
    )
    group.add_argument("--model", help="served model name (openai) or hub id / local path (qwen)")
    group.add_argument("--api-key", help="API key (default: $OPENAI_API_KEY; none needed by local servers)")
    group.add_argument("--timeout", type=float, default=30.0, help="seconds per model call (openai)")
    group.add_argument("--max-retries", type=int, default=2, help="retries with backoff per call (openai)")
    group.add_argument(
        "--strategy",
        choices=STRATEGIES,
        default="overlay",
        help="overlay: numbered grid on one image per question (3 calls a step); crops: one image per tile",
    )
    group.add_argument("--device", default="cpu", help="torch device (qwen)")
    group.add_argument("--dtype", default="auto", help="torch dtype (qwen): auto, float32, bfloat16, float16")


def vlm_spec_from_args(args: argparse.Namespace) -> VLMSpec:
    """The ``VLMSpec`` of parsed ``add_vlm_flags`` flags (``args.vlm`` set); ValueError if invalid."""
    return VLMSpec(
        backend=args.vlm,
        model=args.model or "",
        base_url=args.base_url,
        api_key=args.api_key,
        timeout_s=args.timeout,
        max_retries=args.max_retries,
        strategy=args.strategy,
        device=args.device,
        dtype=args.dtype,
    )
