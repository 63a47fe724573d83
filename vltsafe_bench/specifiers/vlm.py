"""The VLM specifier: a chat-completions call with a structured-output schema built per scene.

This module is the conversation with the server: the request, the deadline, the retries and the
errors. What a valid answer is (the per-scene schema, sent with ``strict: true``, its pydantic
validation and its length limits) is in ``vlm_answer.py``.

Messages: one system message (role, constraint choice, goal choice; ``prompts.py``) and one user
message with the task, the scene's camera note, the objects (with their look/size/place hints
when the scene has them) and the picture as a ``data:image/png;base64`` URL.

Configuration (argument, else environment variable, else default):

| what     | argument   | environment                                      | default              |
|----------|------------|--------------------------------------------------|----------------------|
| model    | ``model``  | ``VLTSAFE_VLM_MODEL``                            | ``gpt-4o-2024-08-06``|
| base URL | ``base_url`` | ``VLTSAFE_VLM_BASE_URL``, ``OPENAI_BASE_URL``  | OpenAI's API         |
| API key  | ``api_key`` | ``VLTSAFE_VLM_API_KEY``, ``OPENAI_API_KEY``     | none (a local server |
|          |            |                                                  | gets a placeholder)  |

Time and retries: ``timeout`` is a deadline for the whole :meth:`~VLMSpecifier.specify` call
from its first request on: every request, the waits between them, and the reading of each answer however slowly a server
sends it (each request runs in a helper thread; at the deadline the call raises and closes the
client's connections). ``max_retries`` bounds the requests after the first, whatever failed: a
connection error, HTTP 408, 409, 429 or 5xx (retried after 0.5 s, 1 s, 2 s ... at most 8 s), or
an invalid answer (retried at once); ``max_retries=0`` sends exactly one request. Refusals,
rejected keys and other HTTP errors are not retried.

Failures (no key for OpenAI, the deadline, HTTP errors, refusals, truncated or invalid answers
once the retries are spent) raise :class:`SpecifierError`, or with ``fallback=True`` return the
offline lexicon's answer, with ``source == FALLBACK_SOURCE`` and a :class:`SpecifierWarning`.
The API key is kept out of ``repr`` and of every message; the server's and the model's text in
a message is escaped (:func:`~vltsafe_bench.specifiers.result.printable`) and cut short.
"""
from __future__ import annotations

import base64
import dataclasses
import io
import os
import threading
import time
import warnings
from typing import Any, NoReturn

import numpy as np

from .interface import ConstraintSpecifier
from .lexicon import OfflineSpecifier
from .prompts import PROMPT_VERSION, system_prompt, user_prompt
from .result import FALLBACK_SOURCE, SpecifierError, SpecifierResult, SpecifierWarning, printable
from .scene import SceneDescription
from .vlm_answer import import_extra, object_keys, response_schema, validate_answer

# object_keys and response_schema (vlm_answer.py) stay importable here, beside the request they shape.
__all__ = ["DEFAULT_MODEL", "VLMSpecifier", "encode_image", "object_keys", "response_schema"]

DEFAULT_MODEL = "gpt-4o-2024-08-06"
_OPENAI_HOST = "api.openai.com"
_LOCAL_PLACEHOLDER_KEY = "no-key"  # OpenAI-compatible local servers usually ignore the key
RETRY_STATUSES = (408, 409, 429)  # and every 5xx
BACKOFF_S = 0.5  # wait before the first retry of a failed request; doubles, at most BACKOFF_MAX_S
BACKOFF_MAX_S = 8.0


def encode_image(image: np.ndarray, image_format: str = "png") -> str:
    """A ``data:image/...;base64,`` URL of an ``(H, W, 3)`` uint8 RGB image."""
    from PIL import Image

    fmt = image_format.lower()
    if fmt not in ("png", "jpeg"):
        raise ValueError(f"image_format {image_format!r} is not 'png' or 'jpeg'")
    buffer = io.BytesIO()
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(
        buffer, format=fmt.upper(), **({"quality": 95} if fmt == "jpeg" else {}))
    return f"data:image/{fmt};base64,{base64.b64encode(buffer.getvalue()).decode('ascii')}"


class _Retryable(Exception):
    """A failed request that another one may fix; the message says what failed."""


class _DeadlinePassed(Exception):
    """The call's deadline passed during a request."""


class VLMSpecifier(ConstraintSpecifier):
    """Ask a vision-language model through an OpenAI-compatible chat-completions API.

    Args:
        model, base_url, api_key: see the module table; arguments override the environment.
        timeout: seconds for the whole call (every request and retry; see the module docstring).
        max_retries: requests after the first, whatever failed (connection errors, HTTP 408,
            409, 429 and 5xx, invalid answers): at most ``1 + max_retries`` requests.
        fallback: on failure, return the offline lexicon's answer (``source`` is
            ``FALLBACK_SOURCE``) with a warning instead of raising :class:`SpecifierError`.
        temperature: sampling temperature; ``None`` leaves it out of the request (some reasoning
            models accept no temperature).
        image_format: ``"png"`` (lossless, default) or ``"jpeg"``.
        seed: sampling seed sent with the request (OpenAI honours it on a best-effort basis).
        max_tokens: cap on the answer's length; ``None`` leaves it to the server (set it for
            servers whose default is short: a 14-object answer needs about 1,000 tokens).
        client: an ``openai.OpenAI`` instance to use instead of building one (its own timeout and
            retries then apply inside each request; at the deadline the call still raises, but
            leaves the client open).
    """

    name = "vlm"
    needs_image = True

    def __init__(self, model: str | None = None, base_url: str | None = None,
                 api_key: str | None = None, *, timeout: float = 60.0, max_retries: int = 2,
                 fallback: bool = False,
                 temperature: float | None = 0.0, image_format: str = "png",
                 seed: int | None = None, max_tokens: int | None = None, client: Any = None):
        self.model = model or os.environ.get("VLTSAFE_VLM_MODEL") or DEFAULT_MODEL
        self.base_url = (base_url or os.environ.get("VLTSAFE_VLM_BASE_URL")
                         or os.environ.get("OPENAI_BASE_URL") or None)
        self._api_key = (api_key or os.environ.get("VLTSAFE_VLM_API_KEY")
                         or os.environ.get("OPENAI_API_KEY") or None)
        if not timeout > 0 or max_retries < 0:
            raise ValueError(f"need timeout > 0 and max_retries >= 0; got {timeout}, {max_retries}")
        if image_format not in ("png", "jpeg"):
            raise ValueError(f"image_format {image_format!r} is not 'png' or 'jpeg'")
        self.timeout = float(timeout)
        self.max_retries = int(max_retries)
        self.fallback = bool(fallback)
        self.temperature = temperature
        self.image_format = image_format
        self.seed = seed
        self.max_tokens = max_tokens
        self._client = client
        self._owns_client = client is None

    def __repr__(self) -> str:
        key = "set" if self._api_key else "not set"
        return (f"VLMSpecifier(model={self.model!r}, base_url={self.base_url!r}, api_key={key}, "
                f"timeout={self.timeout:g}, max_retries={self.max_retries}, "
                f"fallback={self.fallback})")

    # -- request ------------------------------------------------------------------------------

    def build_request(self, scene: SceneDescription) -> dict[str, Any]:
        """The keyword arguments of ``client.chat.completions.create`` for ``scene``."""
        if scene.image is None:
            raise SpecifierError("the vlm specifier needs an image of the scene")
        keys = object_keys(scene.object_names)
        request: dict[str, Any] = {
            "model": self.model,
            "messages": [
                {"role": "system", "content": system_prompt()},
                {"role": "user", "content": [
                    {"type": "text", "text": user_prompt(scene.task, keys, scene.object_names,
                                                         scene.camera_note, scene.object_hints)},
                    {"type": "image_url",
                     "image_url": {"url": encode_image(scene.image, self.image_format)}},
                ]},
            ],
            "response_format": {
                "type": "json_schema",
                "json_schema": {"name": "constraint_answer", "strict": True,
                                "schema": response_schema(keys)},
            },
        }
        if self.temperature is not None:
            request["temperature"] = self.temperature
        if self.seed is not None:
            request["seed"] = int(self.seed)
        if self.max_tokens is not None:
            request["max_tokens"] = int(self.max_tokens)
        return request

    def _where(self) -> str:
        return f"model {self.model!r} at {self.base_url or 'the OpenAI API'}"

    def _scrub(self, text: str, limit: int = 500) -> str:
        """Server or model text for a message: no API key, no control characters, short."""
        if self._api_key and len(self._api_key) >= 4:
            text = text.replace(self._api_key, "<redacted>")
        text = printable(text)
        return text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"

    def _get_client(self):
        if self._client is not None:
            return self._client
        official = self.base_url is None or _OPENAI_HOST in self.base_url
        if self._api_key is None and official:
            raise SpecifierError("no API key for the OpenAI API: set OPENAI_API_KEY (or "
                                 "VLTSAFE_VLM_API_KEY), or point OPENAI_BASE_URL at a local "
                                 "OpenAI-compatible server")
        openai = import_extra("openai")
        # Retries are made here, within the deadline, not by the client.
        self._client = openai.OpenAI(api_key=self._api_key or _LOCAL_PLACEHOLDER_KEY,
                                     base_url=self.base_url, timeout=self.timeout, max_retries=0)
        return self._client

    def _abandon(self, client) -> None:
        """Give up on a request still running in its thread: close our client's connections (its
        read then fails and the thread ends); a client passed in is left open."""
        if self._owns_client and client is self._client:
            self._client = None
            try:
                client.close()
            except Exception:  # noqa: BLE001 - closing is best effort; the call has failed anyway
                pass

    def _call(self, request: dict[str, Any], deadline: float):
        """One request, answered before ``deadline`` (``time.monotonic()``), or raise
        :class:`_DeadlinePassed`, :class:`_Retryable` or :class:`SpecifierError`."""
        client = self._get_client()
        result: dict[str, Any] = {}
        finished = threading.Event()

        def send() -> None:
            try:
                # The client's timeout applies to each read; the wait below bounds the whole.
                result["completion"] = client.chat.completions.create(
                    **request, timeout=max(deadline - time.monotonic(), 0.01))
            except BaseException as exc:  # noqa: BLE001 - handed to the calling thread
                result["error"] = exc
            finally:
                finished.set()

        threading.Thread(target=send, name="vlm-request", daemon=True).start()
        if not finished.wait(max(deadline - time.monotonic(), 0.0)):
            self._abandon(client)
            raise _DeadlinePassed
        error = result.get("error")
        if error is not None:
            self._raise_as_outcome(error)
        return result["completion"]

    def _raise_as_outcome(self, error: BaseException) -> NoReturn:
        """Raise a failed request's ``error`` as what the retry loop acts on: the deadline,
        :class:`_Retryable` (the network, HTTP 408/409/429/5xx) or :class:`SpecifierError`."""
        openai = import_extra("openai")
        if isinstance(error, openai.APITimeoutError):
            raise _DeadlinePassed
        if isinstance(error, openai.APIConnectionError):
            raise _Retryable(f"could not reach the VLM: {self._scrub(str(error))}")
        if isinstance(error, openai.AuthenticationError):
            raise SpecifierError(f"the VLM server rejected the API key (HTTP {error.status_code}, "
                                 f"{self._where()}); check OPENAI_API_KEY")
        if isinstance(error, openai.APIStatusError):
            message = f"the VLM server answered HTTP {error.status_code}: {self._scrub(str(error))}"
            if error.status_code in RETRY_STATUSES or error.status_code >= 500:
                raise _Retryable(message)
            raise SpecifierError(f"{message} ({self._where()})")
        if isinstance(error, openai.OpenAIError):
            raise SpecifierError(f"VLM request failed ({self._where()}): {self._scrub(str(error))}")
        raise error

    # -- answer -------------------------------------------------------------------------------

    def _parse(self, completion, scene: SceneDescription, keys: tuple[str, ...]):
        """The validated answer, or raise SpecifierError (refusal) / ValueError (invalid): the
        envelope (choices, refusal, truncation) is checked here, the content by validate_answer."""
        choices = getattr(completion, "choices", None)
        if not choices:
            raise ValueError("the response has no choices")
        choice = choices[0]
        message = choice.message
        refusal = getattr(message, "refusal", None)
        if refusal:
            raise SpecifierError(f"the VLM refused to answer ({self._where()}): "
                                 f"{self._scrub(str(refusal), 300)}")
        if getattr(choice, "finish_reason", None) == "length":
            raise ValueError("the answer was cut off at the token limit")
        content = message.content
        if not isinstance(content, str) or not content.strip():
            raise ValueError("the answer is empty")
        return validate_answer(content, scene.object_names, keys,
                               source=f"vlm:{self.model} ({PROMPT_VERSION})")

    def _ask(self, scene: SceneDescription) -> SpecifierResult:
        request = self.build_request(scene)
        keys = object_keys(scene.object_names)
        self._get_client()  # importing openai and building the client are not the server's time
        deadline = time.monotonic() + self.timeout
        problems: list[str] = []
        attempts, sent = 1 + self.max_retries, 0
        for attempt in range(attempts):
            try:
                if time.monotonic() >= deadline:
                    raise _DeadlinePassed
                sent += 1
                completion = self._call(request, deadline)
                return self._parse(completion, scene, keys)
            except ValueError as err:  # an invalid answer: ask again at once
                problems.append(self._scrub(str(err)))
            except _Retryable as err:  # the server or the network: wait a little first
                problems.append(str(err))
                if attempt + 1 < attempts:
                    backoff = min(BACKOFF_S * 2 ** attempt, BACKOFF_MAX_S)
                    time.sleep(max(min(backoff, deadline - time.monotonic()), 0.0))
            except _DeadlinePassed:
                earlier = f"; before that: {' | '.join(problems)}" if problems else ""
                raise SpecifierError(
                    f"the VLM call timed out after {self.timeout:g} s ({sent} request(s), "
                    f"{self._where()}){earlier}; raise the timeout or check the "
                    f"server") from None
        raise SpecifierError(f"the VLM gave no valid answer in {attempts} attempt(s) "
                             f"({self._where()}): " + " | ".join(problems)) from None

    def _specify(self, scene: SceneDescription) -> SpecifierResult:
        try:
            return self._ask(scene)
        except SpecifierError as err:
            if not self.fallback:
                raise
            note = f"VLM failed, used the offline lexicon instead: {err}"
            warnings.warn(note, SpecifierWarning, stacklevel=3)
            offline = OfflineSpecifier().specify(scene)
            return dataclasses.replace(offline, source=FALLBACK_SOURCE,
                                       warnings=offline.warnings + (note,))
