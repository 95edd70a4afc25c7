"""OpenAIPerception against a real chat-completions HTTP server on 127.0.0.1 that the tests script."""

from __future__ import annotations

import base64
import contextlib
import io
import json
import re
import threading
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import numpy as np
import openai
import pytest
from PIL import Image

from conftest import CAMERA, make_obs
from taric.config import TaricConfig
from taric.navigator import TaricNavigator
from taric.perception import prompts
from taric.perception.openai_backend import PLACEHOLDER_API_KEY, OpenAIPerception
from taric.perception.vlm import VLMConfig
from taric.types import Phrases

FAST_RETRY = {"retry-after-ms": "5"}
"""Sent with every scripted error so that the client's retries wait 5 ms, not its 0.5 s backoff."""
FULL_VIEW = np.array([0.0, 0.0, 640.0, 480.0])
TILES_4 = np.array([[0, 0, 160, 480], [160, 0, 320, 480], [320, 0, 480, 480], [480, 0, 640, 480.0]])


# -- the scripted server -----------------------------------------------------------------------


@dataclass(frozen=True)
class Reply:
    """200 with this assistant content (a dict is sent as its JSON) and this usage (None: omitted)."""

    content: Any
    usage: tuple[int, int] | None = (120, 30)


@dataclass(frozen=True)
class Good:
    """200 with a well-formed answer to the request's prompt (what an empty script gives too)."""


GOOD = Good()


@dataclass(frozen=True)
class Status:
    """An HTTP error with an OpenAI-style error body."""

    code: int
    headers: dict[str, str] = field(default_factory=lambda: dict(FAST_RETRY))


@dataclass(frozen=True)
class Slow:
    """Answer correctly, but only after ``delay_s`` (longer than the client's timeout)."""

    delay_s: float = 1.0


@dataclass(frozen=True)
class Raw:
    """200, application/json, with this body verbatim (e.g. invalid JSON)."""

    body: bytes


Behaviour = Reply | Good | Status | Slow | Raw
MALFORMED = Raw(b'{"choices": [{"message": {"content": "{\\"scores\\": [0.1')
NO_CHOICES = Raw(b'{"id": "chatcmpl-0", "object": "chat.completion", "choices": []}')
REFUSAL = Reply("I'm sorry, but I can't help with identifying that.")


@dataclass(frozen=True)
class Request:
    """What the server received."""

    path: str
    headers: dict[str, str]
    """Lower-case names."""
    body: dict[str, Any]
    arrived_s: float

    @property
    def content(self) -> list[dict[str, Any]]:
        (message,) = self.body["messages"]
        assert message["role"] == "user"
        return message["content"]

    @property
    def images(self) -> list[Image.Image]:
        images = []
        for part in self.content[:-1]:
            assert part["type"] == "image_url"
            prefix, encoded = part["image_url"]["url"].split(",", 1)
            assert prefix == "data:image/png;base64"
            images.append(Image.open(io.BytesIO(base64.b64decode(encoded, validate=True))))
        return images

    @property
    def prompt(self) -> str:
        last = self.content[-1]
        assert last["type"] == "text"
        return last["text"]


def default_content(prompt: str) -> dict[str, Any]:
    """A well-formed answer to any TARIC prompt: phrases, pyramid lists or n scores."""
    if '"exploration"' in prompt:
        return {"goal": "red library entrance", "exploration": "path along the lawn"}
    if '"coarse"' in prompt:
        return {"coarse": [0.1] * 6, "mid": [0.1] * 24, "fine": [0.1] * 96}
    n = int(re.search(r"with exactly (\d+) numbers", prompt)[1])
    return {"scores": [0.9] * n}


class ChatServer:
    """A chat-completions server on 127.0.0.1: it records every request and answers each from the
    scripted queue (a correct answer to the prompt once the queue is empty). It serves at most
    ``max_requests`` requests and ``lifetime_s`` seconds, then shuts itself down."""

    def __init__(self, max_requests: int = 100, lifetime_s: float = 60.0) -> None:
        self.script: deque[Behaviour] = deque()
        self.requests: list[Request] = []
        self.reject_response_format = False
        self.max_requests = max_requests
        self._lock = threading.Lock()
        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), self._handler_class())
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, args=(0.05,), daemon=True)
        self._timer = threading.Timer(lifetime_s, self._shutdown_soon)
        self._timer.daemon = True
        self._stopped = False

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self._httpd.server_address[1]}/v1"

    def start(self) -> ChatServer:
        self._thread.start()
        self._timer.start()
        return self

    def stop(self) -> None:
        self._timer.cancel()
        with self._lock:
            stopped, self._stopped = self._stopped, True
        if not stopped:
            self._httpd.shutdown()
        self._thread.join(timeout=5.0)
        self._httpd.server_close()

    def _shutdown_soon(self) -> None:
        with self._lock:
            if self._stopped:
                return
            self._stopped = True
        threading.Thread(target=self._halt, daemon=True).start()

    def _halt(self) -> None:
        self._httpd.shutdown()
        self._httpd.server_close()  # later connections are refused rather than left waiting

    def _next(self, request: Request) -> Behaviour | None:
        """Record the request and pop its behaviour; None once the request budget is spent."""
        with self._lock:
            if len(self.requests) >= self.max_requests:
                return None
            self.requests.append(request)
            return self.script.popleft() if self.script else GOOD

    def _handler_class(self) -> type[BaseHTTPRequestHandler]:
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, format: str, *args: Any) -> None:  # quiet
                pass

            def do_POST(self) -> None:
                raw = self.rfile.read(int(self.headers.get("Content-Length", 0)))
                headers = {name.lower(): value for name, value in self.headers.items()}
                request = Request(self.path, headers, json.loads(raw), time.monotonic())
                behaviour = server._next(request)
                with contextlib.suppress(BrokenPipeError, ConnectionResetError):  # the client gave up
                    self._answer(request, behaviour)

            def _answer(self, request: Request, behaviour: Behaviour | None) -> None:
                if behaviour is None:
                    server._shutdown_soon()
                    error = {"error": {"message": "request budget spent"}}
                    return self._send(503, error, {"x-should-retry": "false"})
                if request.path != "/v1/chat/completions":
                    return self._send(404, {"error": {"message": f"no route {request.path}"}}, {})
                if server.reject_response_format and "response_format" in request.body:
                    message = "response_format json_object is not supported by this server"
                    return self._send(400, {"error": {"message": message, "type": "invalid_request"}}, {})
                if isinstance(behaviour, Status):
                    error = {"error": {"message": f"scripted {behaviour.code}", "type": "server_error"}}
                    return self._send(behaviour.code, error, behaviour.headers)
                if isinstance(behaviour, Raw):
                    return self._send_bytes(200, behaviour.body, {})
                if isinstance(behaviour, Slow):
                    time.sleep(min(behaviour.delay_s, 3.0))  # bounded
                if isinstance(behaviour, Good | Slow):
                    behaviour = Reply(default_content(request.prompt))
                content = behaviour.content
                text = content if isinstance(content, str) else json.dumps(content)
                body: dict[str, Any] = {
                    "id": f"chatcmpl-{len(server.requests)}",
                    "object": "chat.completion",
                    "created": 0,
                    "model": request.body.get("model"),
                    "choices": [
                        {
                            "index": 0,
                            "message": {"role": "assistant", "content": text},
                            "finish_reason": "stop",
                        }
                    ],
                }
                if behaviour.usage is not None:
                    prompt_tokens, completion_tokens = behaviour.usage
                    body["usage"] = {
                        "prompt_tokens": prompt_tokens,
                        "completion_tokens": completion_tokens,
                        "total_tokens": prompt_tokens + completion_tokens,
                    }
                return self._send(200, body, {})

            def _send(self, code: int, body: dict[str, Any], headers: dict[str, str]) -> None:
                self._send_bytes(code, json.dumps(body).encode(), headers)

            def _send_bytes(self, code: int, data: bytes, headers: dict[str, str]) -> None:
                self.send_response(code)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                for name, value in headers.items():
                    self.send_header(name, value)
                self.end_headers()
                self.wfile.write(data)

        return Handler


@pytest.fixture
def server(monkeypatch: pytest.MonkeyPatch) -> Iterator[ChatServer]:
    monkeypatch.setenv("NO_PROXY", "127.0.0.1")
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    chat_server = ChatServer().start()
    yield chat_server
    chat_server.stop()


def backend_for(server: ChatServer, **kwargs: Any) -> OpenAIPerception:
    options: dict[str, Any] = {"api_key": "sk-test", "timeout": 5.0, "max_retries": 2} | kwargs
    return OpenAIPerception(server.url, "Qwen/Qwen3-VL-4B-Instruct", **options)


# -- the happy path ----------------------------------------------------------------------------


def test_instruction_is_one_text_only_turn(server: ChatServer) -> None:
    backend = backend_for(server)
    instruction = "Deliver the package to the red library entrance, follow the path along the lawn."
    assert backend.parse_instruction(instruction) == Phrases(
        goal="red library entrance", exploration="path along the lawn"
    )
    (request,) = server.requests
    assert request.path == "/v1/chat/completions"
    assert request.content == [{"type": "text", "text": prompts.instruction_prompt(instruction)}]
    body = request.body
    assert body["model"] == "Qwen/Qwen3-VL-4B-Instruct"
    assert body["response_format"] == {"type": "json_object"}
    assert body["max_tokens"] == VLMConfig().max_new_tokens and body["temperature"] == 0.0
    assert "stream" not in body or body["stream"] is False
    stats = backend.stats
    assert (stats.calls, stats.failures, stats.prompt_tokens, stats.completion_tokens) == (1, 0, 120, 30)


@pytest.mark.parametrize(
    ("question", "n_images", "expected"),
    [
        ("tiles", 1, {"scores": [0.1, 0.9, 0.4, 0.0]}),
        ("pyramid", 3, {"coarse": [0.2] * 6, "mid": [0.3] * 24, "fine": [0.4] * 96}),
        ("sectors", 1, {"scores": [0.5] * 9 + [1.0]}),
    ],
)
def test_each_question_is_one_call_with_png_images_first(
    server: ChatServer, question: str, n_images: int, expected: dict[str, list[float]]
) -> None:
    backend = backend_for(server)
    server.script.append(Reply(expected, usage=(900, 40)))
    obs = make_obs(0.0, 0.0, 0.0)
    if question == "tiles":
        result = backend.score_tiles(obs, TILES_4, "path along the lawn")
        prompt = prompts.tile_prompt("path along the lawn", 4, "overlay")
    elif question == "pyramid":
        result = backend.score_pyramid(obs, FULL_VIEW, "red library entrance")
        prompt = prompts.pyramid_prompt("red library entrance", {"coarse": 6, "mid": 24, "fine": 96})
    else:
        result = backend.score_sectors(obs, 10)
        prompt = prompts.sector_prompt(10, "overlay")
    values = result if question == "pyramid" else (result,)
    for got, want in zip(values, expected.values(), strict=True):
        np.testing.assert_allclose(got, want)
    (request,) = server.requests
    images = request.images
    assert len(images) == n_images and request.prompt == prompt
    assert all(image.format == "PNG" and max(image.size) <= 640 for image in images)
    assert (backend.stats.calls, backend.stats.failures) == (1, 0)
    assert (backend.stats.prompt_tokens, backend.stats.completion_tokens) == (900, 40)


def test_json_mode_off_and_temperature_reach_the_server(server: ChatServer) -> None:
    backend = backend_for(server, json_mode=False, temperature=0.7)
    assert backend.score_sectors(make_obs(0.0, 0.0, 0.0), 10) is not None
    (request,) = server.requests
    assert "response_format" not in request.body and request.body["temperature"] == 0.7


def test_missing_usage_counts_zero_tokens(server: ChatServer) -> None:
    backend = backend_for(server)
    server.script.append(Reply({"scores": [0.5] * 10}, usage=None))
    assert backend.score_sectors(make_obs(0.0, 0.0, 0.0), 10) is not None
    assert (backend.stats.prompt_tokens, backend.stats.completion_tokens) == (0, 0)


# -- retries, timeouts, bad replies ------------------------------------------------------------


@pytest.mark.parametrize("code", [500, 503, 429])
def test_a_retryable_error_is_retried_by_the_client(server: ChatServer, code: int) -> None:
    backend = backend_for(server)
    server.script.append(Status(code))
    scores = backend.score_tiles(make_obs(0.0, 0.0, 0.0), TILES_4, "lawn")
    np.testing.assert_allclose(scores, 0.9)
    assert (backend.stats.calls, backend.stats.failed_calls, len(server.requests)) == (1, 0, 2)
    assert server.requests[0].body == server.requests[1].body


@pytest.mark.parametrize("headers", [{"Retry-After": "0.3"}, {"retry-after-ms": "300", "Retry-After": "9"}])
def test_rate_limit_waits_as_long_as_the_server_asks(server: ChatServer, headers: dict[str, str]) -> None:
    backend = backend_for(server)
    server.script.append(Status(429, headers))
    assert backend.score_sectors(make_obs(0.0, 0.0, 0.0), 10) is not None
    first, second = server.requests
    assert second.arrived_s - first.arrived_s >= 0.25  # 0.3 s asked; the default backoff is <= 0.5 s
    assert (backend.stats.calls, backend.stats.failures) == (1, 0)


def test_retries_exhausted_is_no_evidence_with_a_reason(server: ChatServer) -> None:
    backend = backend_for(server, max_retries=2)
    server.script.extend([Status(500)] * 3)
    assert backend.score_tiles(make_obs(0.0, 0.0, 0.0), TILES_4, "lawn") is None
    assert len(server.requests) == 3
    stats = backend.stats
    assert (stats.calls, stats.failed_calls, stats.rejected_replies) == (1, 1, 0)
    assert stats.reasons == {"tiles: InternalServerError": 1}


def test_client_errors_are_not_retried(server: ChatServer) -> None:
    backend = backend_for(server)
    server.script.append(Status(401))
    assert backend.score_sectors(make_obs(0.0, 0.0, 0.0), 10) is None
    assert len(server.requests) == 1
    assert backend.stats.reasons == {"sectors: AuthenticationError": 1}


def test_timeout_is_no_evidence_and_returns_before_the_server_answers(server: ChatServer) -> None:
    backend = backend_for(server, timeout=0.3, max_retries=0)
    server.script.append(Slow(delay_s=2.0))
    start = time.monotonic()
    assert backend.score_sectors(make_obs(0.0, 0.0, 0.0), 10) is None
    assert time.monotonic() - start < 1.5  # the slow answer would take 2 s
    assert (backend.stats.failed_calls, len(server.requests)) == (1, 1)
    assert backend.stats.reasons == {"sectors: APITimeoutError": 1}


def test_a_timed_out_attempt_is_retried(server: ChatServer) -> None:
    backend = backend_for(server, timeout=0.3, max_retries=1)
    server.script.append(Slow(delay_s=1.0))
    assert backend.score_sectors(make_obs(0.0, 0.0, 0.0), 10) is not None
    assert (backend.stats.failures, len(server.requests)) == (0, 2)


@pytest.mark.parametrize(("body", "error"), [(MALFORMED, "JSONDecodeError"), (NO_CHOICES, "RuntimeError")])
def test_an_unreadable_server_reply_is_a_failed_call(server: ChatServer, body: Raw, error: str) -> None:
    backend = backend_for(server)
    server.script.append(body)
    assert backend.score_pyramid(make_obs(0.0, 0.0, 0.0), FULL_VIEW, "library") is None
    assert (backend.stats.failed_calls, backend.stats.rejected_replies, len(server.requests)) == (1, 0, 1)
    assert backend.stats.reasons == {f"pyramid: {error}": 1}


def test_wrong_number_of_scores_is_a_rejected_reply(server: ChatServer) -> None:
    backend = backend_for(server)
    server.script.append(Reply({"scores": [0.1, 0.2, 0.3]}))
    assert backend.score_tiles(make_obs(0.0, 0.0, 0.0), TILES_4, "lawn") is None
    stats = backend.stats
    assert (stats.calls, stats.failed_calls, stats.rejected_replies) == (1, 0, 1)
    (reason,) = stats.reasons
    assert reason.startswith("tiles: ") and re.search(r"\b4\b", reason) and re.search(r"\b3\b", reason)


def test_a_refusal_is_a_rejected_reply(server: ChatServer) -> None:
    backend = backend_for(server)
    server.script.append(REFUSAL)
    assert backend.score_sectors(make_obs(0.0, 0.0, 0.0), 10) is None
    assert (backend.stats.failed_calls, backend.stats.rejected_replies) == (0, 1)
    (reason,) = backend.stats.reasons
    assert reason.startswith("sectors: ")


def test_a_server_without_json_mode_is_asked_again_without_it_once(server: ChatServer) -> None:
    server.reject_response_format = True
    backend = backend_for(server)
    obs = make_obs(0.0, 0.0, 0.0)
    assert backend.score_sectors(obs, 10) is not None
    assert not backend.response_format_supported
    assert backend.score_tiles(obs, TILES_4, "lawn") is not None
    assert ["response_format" in r.body for r in server.requests] == [True, False, False]
    assert (backend.stats.calls, backend.stats.failures) == (2, 0)


def test_a_400_for_another_reason_keeps_json_mode(server: ChatServer) -> None:
    backend = backend_for(server)
    server.script.extend([Status(400), Status(400)])
    assert backend.score_sectors(make_obs(0.0, 0.0, 0.0), 10) is None
    assert backend.response_format_supported
    assert ["response_format" in r.body for r in server.requests] == [True, False]
    assert backend.stats.reasons == {"sectors: BadRequestError": 1}


# -- navigation over a failing server ----------------------------------------------------------


def test_navigation_survives_a_scripted_sequence_of_failures(server: ChatServer) -> None:
    """25 questions (instruction + 8 steps x tiles, pyramid, sectors), each consuming the script in
    order; with max_retries=1 a single error is absorbed by the client, two in a row are not."""
    backend = backend_for(server, timeout=0.3, max_retries=1)
    server.script.extend(
        [
            GOOD,  # instruction
            *(GOOD, GOOD, GOOD),  # step 1
            *(Status(500), GOOD, GOOD, Status(502), Status(500)),  # 2: tiles retried; sectors fail
            *(Slow(1.0), Slow(1.0), MALFORMED, GOOD),  # 3: tiles time out twice; pyramid malformed
            *(Reply({"scores": [0.5] * 3}), REFUSAL, Status(429), GOOD),  # 4: wrong count, refusal
        ]
    )  # steps 5-8: the empty script answers correctly

    navigator = TaricNavigator(TaricConfig(), backend, CAMERA, np.random.default_rng(0))
    navigator.reset("Deliver the package to the red library entrance, follow the path along the lawn.")
    guidance = [navigator.step(make_obs(1.0 * k, 0.0, 0.0, stamp_s=float(k))) for k in range(8)]

    assert navigator.phrases == Phrases(goal="red library entrance", exploration="path along the lawn")
    assert [g.perception_ok for g in guidance] == [True, False, False, False, True, True, True, True]
    assert navigator.stats.steps == 8 and sum(navigator.stats.modes.values()) == 8
    assert navigator.stats.failures == {"sectors": 1, "exploration": 2, "goal": 2}
    stats = backend.stats
    assert (stats.calls, stats.failed_calls, stats.rejected_replies) == (25, 3, 2)
    assert stats.reasons["sectors: InternalServerError"] == 1
    assert stats.reasons["tiles: APITimeoutError"] == 1
    assert stats.reasons["pyramid: JSONDecodeError"] == 1
    assert sum(n for reason, n in stats.reasons.items() if reason.startswith("tiles: ")) == 2
    assert sum(n for reason, n in stats.reasons.items() if reason.startswith("pyramid: ")) == 2
    assert len(server.requests) == 25 + 4  # four attempts were retries
    assert stats.prompt_tokens == 120 * (25 - 3)  # every answered call reported usage


# -- construction ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"base_url": ""}, "base_url"),
        ({"base_url": None}, "base_url"),
        ({"model": "  "}, "model"),
        ({"timeout": 0.0}, "timeout"),
        ({"timeout": -1.0}, "timeout"),
        ({"timeout": float("inf")}, "timeout"),
        ({"max_retries": -1}, "max_retries"),
        ({"max_retries": 1.5}, "max_retries"),
        ({"temperature": -0.1}, "temperature"),
        ({"temperature": float("nan")}, "temperature"),
    ],
)
def test_constructor_rejects_bad_arguments(kwargs: dict[str, Any], match: str) -> None:
    arguments = {"base_url": "http://127.0.0.1:1/v1", "model": "m"} | kwargs
    with pytest.raises(ValueError, match=match):
        OpenAIPerception(**arguments)


def test_constructor_rejects_a_non_str_api_key() -> None:
    with pytest.raises(TypeError, match="api_key"):
        OpenAIPerception("http://127.0.0.1:1/v1", "m", api_key=123)  # type: ignore[arg-type]


def test_api_key_comes_from_the_environment(server: ChatServer, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", "sk-from-env")
    backend_for(server, api_key=None).parse_instruction("Go to the red door.")
    backend_for(server, api_key="sk-explicit").parse_instruction("Go to the red door.")
    monkeypatch.delenv("OPENAI_API_KEY")
    backend_for(server, api_key=None).parse_instruction("Go to the red door.")
    authorization = [r.headers.get("authorization") for r in server.requests]
    assert authorization == ["Bearer sk-from-env", "Bearer sk-explicit", f"Bearer {PLACEHOLDER_API_KEY}"]


def test_an_injected_client_is_used(server: ChatServer) -> None:
    client = openai.OpenAI(base_url=server.url, api_key="sk-injected", max_retries=0)
    backend = OpenAIPerception("http://unused.invalid/v1", "gpt-4o", client=client)
    assert backend.client is client
    assert backend.score_sectors(make_obs(0.0, 0.0, 0.0), 10) is not None
    (request,) = server.requests
    assert request.headers["authorization"] == "Bearer sk-injected" and request.body["model"] == "gpt-4o"
    backend.close()  # leaves an injected client open
    assert not client.is_closed()


def test_the_test_server_stops_by_itself_after_its_request_budget() -> None:
    server = ChatServer(max_requests=1).start()
    try:
        backend = backend_for(server, max_retries=0)
        obs = make_obs(0.0, 0.0, 0.0)
        assert backend.score_sectors(obs, 10) is not None
        assert backend.score_sectors(obs, 10) is None  # 503, and the server shuts down
        server._thread.join(timeout=5.0)
        assert not server._thread.is_alive()
        assert backend.score_sectors(obs, 10) is None  # nobody listens any more
        assert backend.stats.reasons == {"sectors: InternalServerError": 1, "sectors: APIConnectionError": 1}
        assert len(server.requests) == 1
    finally:
        server.stop()
