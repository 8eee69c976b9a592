"""An OpenAI-compatible chat-completions client: hosted services and local servers alike.

``POST {url}/chat/completions`` with ``model``, ``messages`` and, where the server takes
it, a JSON-schema ``response_format`` (falling back to ``json_object`` and then to plain
text when the server refuses it: llama.cpp's server, vLLM, Ollama and hosted APIs differ).
Retries with exponential backoff (honouring ``Retry-After``) on 408/409/429/5xx,
timeouts and dropped connections. Needs ``httpx`` (``pip install 'jaxrisk[llm]'``).
"""

import os
import random
import threading
import time
from dataclasses import dataclass, field

RETRY_STATUS = (408, 409, 429, 500, 502, 503, 504)
KEY_VARIABLES = ("JAXRISK_LLM_API_KEY", "OPENAI_API_KEY")


class EndpointError(RuntimeError):
    """The endpoint kept failing (after the retries) or refused the request."""


def api_key_from_environment() -> str | None:
    """``JAXRISK_LLM_API_KEY``, else ``OPENAI_API_KEY``, else None (local servers)."""
    return next((os.environ[v] for v in KEY_VARIABLES if os.environ.get(v)), None)


@dataclass
class ChatEndpoint:
    """Where and how to ask.

    Attributes:
        url: the API base, e.g. ``https://api.openai.com/v1`` or ``http://127.0.0.1:8080/v1``.
        model: the model name the server expects.
        api_key: sent as a bearer token when given.
        timeout: seconds per request.
        retries: further attempts after a retryable failure.
        backoff: first wait in seconds, doubled per attempt (with jitter), capped at 60.
        temperature: sampling temperature (0: as repeatable as the server allows).
    """

    url: str
    model: str
    api_key: str | None = None
    timeout: float = 60.0
    retries: int = 4
    backoff: float = 1.0
    temperature: float = 0.0
    _formats: list = field(default_factory=lambda: ["json_schema", "json_object", None])
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _client: object = field(default=None, repr=False)

    def __post_init__(self):
        if not self.url.startswith(("http://", "https://")):
            raise ValueError(f"url must start with http:// or https://, got {self.url!r}")
        if not self.model:
            raise ValueError("model must be a non-empty name")
        if self.timeout <= 0 or self.retries < 0 or self.backoff < 0:
            raise ValueError("timeout must be > 0, retries and backoff ≥ 0")

    def _http(self):
        with self._lock:
            if self._client is None:
                try:
                    import httpx
                except ImportError as err:
                    raise ImportError(
                        "the LLM prior needs httpx: pip install 'jaxrisk[llm]'"
                    ) from err
                headers = {"Authorization": f"Bearer {self.api_key}"} if self.api_key else {}
                self._client = httpx.Client(headers=headers, timeout=self.timeout)
            return self._client

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None

    def chat(self, messages: list[dict], schema: dict | None = None, name: str = "answer") -> str:
        """The assistant's reply text to ``messages``.

        Raises:
            EndpointError: after the retries, or a non-retryable HTTP error (its body quoted).
        """
        import httpx

        client = self._http()
        target = self.url.rstrip("/") + "/chat/completions"
        attempt = 0
        while True:
            form = self._formats[0] if schema is not None else None
            body = {"model": self.model, "messages": messages, "temperature": self.temperature}
            if form == "json_schema":
                body["response_format"] = {
                    "type": "json_schema",
                    "json_schema": {"name": name, "schema": schema, "strict": True},
                }
            elif form == "json_object":
                body["response_format"] = {"type": "json_object"}
            try:
                reply = client.post(target, json=body)
            except (httpx.TimeoutException, httpx.TransportError) as err:
                why, wait = f"{type(err).__name__}: {err}", None
            else:
                if reply.status_code == 200:
                    return _content(reply, target)
                text = reply.text[:300]
                if reply.status_code in (400, 422) and form is not None and _about_format(text):
                    with self._lock:  # this server does not take that response_format
                        if self._formats and self._formats[0] == form:
                            self._formats.pop(0)
                    continue
                if reply.status_code not in RETRY_STATUS:
                    raise EndpointError(f"{target}: HTTP {reply.status_code}: {text}")
                why, wait = f"HTTP {reply.status_code}: {text}", _retry_after(reply)
            if attempt >= self.retries:
                raise EndpointError(f"{target}: gave up after {attempt + 1} attempts ({why})")
            pause = min(60.0, self.backoff * 2**attempt) * (0.5 + random.random() / 2)
            time.sleep(pause if wait is None else min(wait, 60.0))
            attempt += 1


def _about_format(text: str) -> bool:
    text = text.lower()
    return any(word in text for word in ("response_format", "json_schema", "json schema"))


def _retry_after(reply) -> float | None:
    try:
        return max(0.0, float(reply.headers.get("retry-after", "")))
    except ValueError:
        return None


def _content(reply, target: str) -> str:
    try:
        message = reply.json()["choices"][0]["message"]
        text = message.get("content")
    except (ValueError, KeyError, IndexError, TypeError) as err:
        got = reply.text[:200]
        raise EndpointError(f"{target}: not a chat-completions reply: {got!r}") from err
    if not isinstance(text, str):
        raise EndpointError(f"{target}: the reply has no text content: {reply.text[:200]!r}")
    return text
