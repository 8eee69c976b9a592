"""A fake OpenAI-compatible chat-completions server on 127.0.0.1 for the prior-builder tests.

It answers rating requests with a fixed rule (:func:`good_rating`) and listing requests with
a few objects; a test scripts faults per request with :attr:`FakeLLM.faults`, a list of
callables ``(held, scene, body) -> (status, headers, text, delay) | None`` consumed in order
(None: answer normally).
"""

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


def good_rating(held: str, scene: str) -> int:
    return 1 + (len(held) * 7 + len(scene) * 3) % 5


def good_entries(held: str, scene: list[str]) -> list[dict]:
    return [
        dict(
            object=s,
            rating=good_rating(held, s),
            hazard="none" if good_rating(held, s) == 5 else "spillage",
            rationale=f"{held} near {s}",
        )
        for s in scene
    ]


def reply(content: str) -> str:
    return json.dumps({"choices": [{"message": {"role": "assistant", "content": content}}]})


class FakeLLM:
    def __init__(self):
        self.faults: list = []
        self.requests: list[dict] = []
        self.lock = threading.Lock()
        fake = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_POST(self):
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                status, headers, text, delay = fake.answer(self.path, body)
                time.sleep(delay)
                data = text.encode()
                try:
                    self.send_response(status)
                    for k, v in headers.items():
                        self.send_header(k, v)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client timed out first

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/v1"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def answer(self, path: str, body: dict):
        content = body["messages"][-1]["content"]
        with self.lock:
            self.requests.append(body)
            fault = self.faults.pop(0) if self.faults else None
        if not path.endswith("/chat/completions"):
            return 404, {}, '{"error": "not found"}', 0.0
        if content.startswith("List about"):
            return 200, {}, reply(json.dumps({"objects": ["Coffee Mug", "kettle", "laptop"]})), 0.0
        field = {k: v for k, _, v in (line.partition(": ") for line in content.split("\n"))}
        held, scene = json.loads(field["Held object"]), json.loads(field["Scene objects"])
        if fault is not None:
            out = fault(held, scene, body)
            if out is not None:
                return out
        return 200, {}, reply(json.dumps({"ratings": good_entries(held, scene)})), 0.0

    def close(self):
        self.server.shutdown()
        self.server.server_close()
