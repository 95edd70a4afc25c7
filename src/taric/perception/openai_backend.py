"""A VLM backend for any server that speaks the OpenAI chat-completions protocol.

``OpenAIPerception`` implements only ``complete``: one user message with the images (base64 PNG
``data:`` URLs) followed by the prompt text. Prompts, images, parsing and failure counting are
``VLMPerception``'s job. It uses the official ``openai`` client (``pip install openai``), which
gives each call its ``timeout`` and retries 408, 409, 429, 5xx and connection errors (timeouts
included) up to ``max_retries`` times with exponential backoff (0.5 s doubling, capped at 8 s,
less up to 25 % jitter), or after the server's ``retry-after-ms`` / ``Retry-After`` delay when it
sends one between 0 and 120 s (a longer one is not retried).

Decisions:

* **Completion budget.** The request sets ``max_tokens``, not ``max_completion_tokens`` (which the
  client documents as its successor): the OpenAI API still accepts ``max_tokens`` for gpt-4o-class
  models (reasoning models such as the o-series reject it), vLLM takes both, and Ollama's
  compatibility page lists only ``max_tokens``. (Not checked here for SGLang, LM Studio and Gemini;
  they are commonly used with ``max_tokens``.)
* **JSON mode.** With ``json_mode`` (default) every question is sent with
  ``response_format={"type": "json_object"}``. A server that rejects it with HTTP 400 (LM Studio
  takes only ``json_schema``, for one) gets the same request once more without it; when that
  retry succeeds, JSON mode stays off for the rest of this backend's life
  (``response_format_supported`` turns False), so each later call costs one request again. A
  400 for another reason fails the retry too and changes nothing.
* **API key.** ``api_key``, else the standard ``OPENAI_API_KEY`` environment variable, else the
  placeholder ``"EMPTY"``: local servers without authentication (vLLM, SGLang, Ollama, LM Studio)
  ignore the key, but the client refuses to start without one.

Serving (each checked against its project's documentation unless marked otherwise):

* vLLM::

      vllm serve Qwen/Qwen3-VL-4B-Instruct --port 8000 --limit-mm-per-prompt '{"image": 16}'

  ``OpenAIPerception("http://localhost:8000/v1", "Qwen/Qwen3-VL-4B-Instruct")``. The overlay
  strategy sends at most 3 images a request; ``"crops"`` sends one per tile or sector (10
  sectors by default) and 96 for the pyramid's fine level, which needs ``'{"image": 96}'``.
* SGLang::

      python3 -m sglang.launch_server --model-path Qwen/Qwen2.5-VL-7B-Instruct --port 30000

  ``OpenAIPerception("http://localhost:30000/v1", "Qwen/Qwen2.5-VL-7B-Instruct")``.
* Ollama: ``ollama pull qwen2.5vl:7b`` (the installed service, or ``ollama serve``, listens on
  port 11434), then
  ``OpenAIPerception("http://localhost:11434/v1", "qwen2.5vl:7b")``.
* LM Studio: load a vision model and start the server in the Developer tab or with
  ``lms server start`` (port 1234), then
  ``OpenAIPerception("http://localhost:1234/v1", "<model id shown by LM Studio>")``.
  (Its json_object refusal is reported by third parties, not in LM Studio's own docs; the
  fallback above covers either case.)
* OpenAI: ``OpenAIPerception("https://api.openai.com/v1", "gpt-4o")`` with ``OPENAI_API_KEY`` set.
* Gemini: ``OpenAIPerception("https://generativelanguage.googleapis.com/v1beta/openai/",
  "gemini-2.5-flash", api_key=os.environ["GEMINI_API_KEY"])``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from PIL import Image

from taric.perception.overlay import data_url
from taric.perception.vlm import ModelReply, VLMConfig, VLMPerception

if TYPE_CHECKING:
    import openai

__all__ = ["PLACEHOLDER_API_KEY", "OpenAIPerception"]

PLACEHOLDER_API_KEY = "EMPTY"
"""Sent when neither ``api_key`` nor ``OPENAI_API_KEY`` is set (local servers ignore it)."""


def _import_openai() -> Any:
    try:
        import openai
    except ImportError as error:  # pragma: no cover - depends on the environment
        raise ImportError("OpenAIPerception needs the official OpenAI client: pip install openai") from error
    return openai


class OpenAIPerception(VLMPerception):
    """``Perception`` from a VLM behind an OpenAI-compatible chat-completions endpoint.

    Args:
        base_url: the server's API root, e.g. ``"http://localhost:8000/v1"``.
        model: the model name the server knows, e.g. ``"Qwen/Qwen3-VL-4B-Instruct"``.
        api_key: bearer token; None reads ``OPENAI_API_KEY``, and without it sends ``"EMPTY"``.
        timeout: seconds one HTTP attempt may take before it is abandoned (and retried).
        max_retries: retries of a timed-out, refused or 408/409/429/5xx attempt; 0 disables them.
        json_mode: ask for ``response_format={"type": "json_object"}`` (see the module docstring).
        temperature: sampling temperature; 0 for repeatable scores.
        config: how questions become images and prompts.
        client: a preconfigured ``openai.OpenAI`` (custom ``http_client``, headers, Azure, ...);
            when given, ``base_url``, ``api_key``, ``timeout`` and ``max_retries`` are not
            applied to it (they are still validated).
    """

    def __init__(
        self,
        base_url: str,
        model: str,
        api_key: str | None = None,
        timeout: float = 30.0,
        max_retries: int = 2,
        json_mode: bool = True,
        temperature: float = 0.0,
        config: VLMConfig | None = None,
        client: openai.OpenAI | None = None,
    ) -> None:
        super().__init__(config)
        for name, value in (("base_url", base_url), ("model", model)):
            if not isinstance(value, str) or not value.strip():
                raise ValueError(f"{name} must be a non-empty str, actual value: {value!r}")
        if api_key is not None and not isinstance(api_key, str):
            raise TypeError(f"api_key must be a str or None, actual type: {type(api_key).__name__}")
        if isinstance(timeout, bool) or not isinstance(timeout, int | float) or not timeout > 0.0:
            raise ValueError(f"timeout must be a number of seconds > 0, actual value: {timeout!r}")
        if not math.isfinite(timeout):
            raise ValueError(f"timeout must be finite, actual value: {timeout!r}")
        if isinstance(max_retries, bool) or not isinstance(max_retries, int) or max_retries < 0:
            raise ValueError(f"max_retries must be an int >= 0, actual value: {max_retries!r}")
        if (
            isinstance(temperature, bool)
            or not isinstance(temperature, int | float)
            or not 0.0 <= temperature < math.inf
        ):
            raise ValueError(f"temperature must be a finite number >= 0, actual value: {temperature!r}")
        self._openai = _import_openai()
        self.base_url = base_url
        self.model = model
        self.timeout = float(timeout)
        self.max_retries = max_retries
        self.json_mode = bool(json_mode)
        self.temperature = float(temperature)
        self._owns_client = client is None
        if client is None:
            key = api_key if api_key is not None else os.environ.get("OPENAI_API_KEY")
            client = self._openai.OpenAI(
                base_url=base_url,
                api_key=key or PLACEHOLDER_API_KEY,
                timeout=self.timeout,
                max_retries=max_retries,
            )
        self.client = client
        self._response_format_supported = True

    @property
    def response_format_supported(self) -> bool:
        """False once the server rejected ``response_format`` and the plain request succeeded."""
        return self._response_format_supported

    def complete(self, prompt: str, images: Sequence[Image.Image], *, json_object: bool) -> ModelReply:
        """One chat turn: the images, then the prompt, in one user message; raises on any failure."""
        content: list[dict[str, Any]] = [
            {"type": "image_url", "image_url": {"url": data_url(image)}} for image in images
        ]
        content.append({"type": "text", "text": prompt})
        request: dict[str, Any] = {
            "model": self.model,
            "messages": [{"role": "user", "content": content}],
            "max_tokens": self.vlm_config.max_new_tokens,
            "temperature": self.temperature,
        }
        if self.json_mode and json_object and self._response_format_supported:
            try:
                response = self.client.chat.completions.create(
                    **request, response_format={"type": "json_object"}
                )
            except self._openai.BadRequestError:
                response = self.client.chat.completions.create(**request)  # raises if 400 again
                self._response_format_supported = False
        else:
            response = self.client.chat.completions.create(**request)
        return _reply(response)

    def close(self) -> None:
        """Release the HTTP connections of the client this backend created (not an injected one)."""
        if self._owns_client:
            self.client.close()


def _reply(response: Any) -> ModelReply:
    """The first choice's text and the token usage (0 where the server reports none)."""
    choices = getattr(response, "choices", None)
    if not choices:
        raise RuntimeError(f"the server's reply has no choices: {response!r:.200}")
    message = getattr(choices[0], "message", None)
    text = getattr(message, "content", None)
    usage = getattr(response, "usage", None)
    return ModelReply(
        text=text if isinstance(text, str) else "",
        prompt_tokens=int(getattr(usage, "prompt_tokens", 0) or 0),
        completion_tokens=int(getattr(usage, "completion_tokens", 0) or 0),
    )
