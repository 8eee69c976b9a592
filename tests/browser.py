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
