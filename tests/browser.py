"""A real headless browser for the HTML reports: Debian's chromium, run offline.

``render(path)`` loads a page from disk with every network request refused (the pages
must not need one), runs its scripts, and returns the DOM as the browser built it and a
screenshot — what a person opening the file sees.
"""

import os
import shutil
import subprocess

import cv2
import numpy as np
import pytest

NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def browser() -> str:
    """The browser binary (the test is skipped, naming how to install one, without it)."""
    for name in NAMES:
        if found := shutil.which(name):
            return found
    pytest.skip("no headless browser: apt-get install chromium (.ci/run installs it)")


def _run(args: list[str], tmp) -> subprocess.CompletedProcess:
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--no-first-run",
        "--host-resolver-rules=MAP * ~NOTFOUND",  # offline: any network request fails
        f"--user-data-dir={tmp}",
    ]
    env = dict(os.environ, HOME=str(tmp))
    return subprocess.run(
        [browser(), *flags, *args], capture_output=True, text=True, timeout=120, env=env
    )


def render(path, tmp, size: tuple[int, int] = (1280, 2400)) -> tuple[str, np.ndarray]:
    """``(dom, screenshot RGB [H, W, 3])`` of the page at ``path``."""
    url = "file://" + os.path.abspath(path)
    dom = _run(["--dump-dom", url], tmp)
    assert dom.returncode == 0 and "<html" in dom.stdout, dom.stderr[-2000:]
    shot = os.path.join(tmp, "screenshot.png")
    pic = _run([f"--screenshot={shot}", f"--window-size={size[0]},{size[1]}", url], tmp)
    assert pic.returncode == 0 and os.path.isfile(shot), pic.stderr[-2000:]
    image = cv2.imread(shot)[..., ::-1]
    return dom.stdout, image


def self_contained(html: str) -> None:
    """No reference to anything outside the file."""
    for marker in ('src="http', "src='http", 'href="http', "url(http", "@import", "//cdn"):
        assert marker not in html, f"the page loads {marker!r}"


class DevTools:
    """A page in headless chromium driven over the DevTools protocol on a pipe (no
    network, no client library): ``evaluate(expression)`` runs JavaScript in the page as a
    person's click would, and returns its value."""

    def __init__(self, path, tmp):
        import json

        self._json = json
        to_child, self._write = os.pipe()
        self._read, from_child = os.pipe()

        def fds():  # the protocol's pipe is the child's fds 3 (in) and 4 (out)
            a, b = os.dup(to_child), os.dup(from_child)  # clear of 3 and 4 first
            os.dup2(a, 3)
            os.dup2(b, 4)

        flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 "--no-first-run", "--host-resolver-rules=MAP * ~NOTFOUND",
                 f"--user-data-dir={tmp}", "--remote-debugging-pipe", "about:blank"]  # fmt: skip
        self._proc = subprocess.Popen(
            [browser(), *flags], preexec_fn=fds, close_fds=False, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, env=dict(os.environ, HOME=str(tmp)),
        )  # fmt: skip
        os.close(to_child)
        os.close(from_child)
        self._buffer, self._id = b"", 0
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self._session = self.call("Target.attachToTarget", targetId=target, flatten=True)[
            "sessionId"
        ]
        self.call("Page.enable", session=True)
        self.call("Page.navigate", session=True, url="file://" + os.path.abspath(path))
        self._wait("Page.loadEventFired")

    def _message(self) -> dict:
        import select

        while b"\0" not in self._buffer:
            ready, _, _ = select.select([self._read], [], [], 60)
            assert ready, "the browser did not answer in 60 s"
            chunk = os.read(self._read, 1 << 20)
            assert chunk, "the browser closed its pipe"
            self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return self._json.loads(raw)

    def _wait(self, method: str) -> dict:
        while (msg := self._message()).get("method") != method:
            pass
        return msg

    def call(self, method: str, session: bool = False, **params) -> dict:
        self._id += 1
        msg = dict(id=self._id, method=method, params=params)
        if session:
            msg["sessionId"] = self._session
        os.write(self._write, self._json.dumps(msg).encode() + b"\0")
        while (reply := self._message()).get("id") != self._id:
            pass
        assert "error" not in reply, reply
        return reply["result"]

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", session=True, expression=expression,
                           returnByValue=True)  # fmt: skip
        assert "exceptionDetails" not in result, result
        return result["result"].get("value")

    def close(self) -> None:
        os.close(self._write)
        os.close(self._read)
        self._proc.kill()
        self._proc.wait(timeout=30)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
