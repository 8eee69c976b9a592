"""A resumable on-disk cache of rated pairs: one JSON line per answer, appended and synced.

Keyed by (model, prompt version, held, scene) with names in lower case, so an interrupted
build of 60,000 pairs continues where it stopped, and a new model or prompt wording asks
afresh. A line cut short by a kill is skipped on reading (and counted).
"""

import json
import os
import threading

from jaxrisk.prior.prompts import Answer


def pair_key(model: str, version: str, held: str, scene: str) -> tuple[str, str, str, str]:
    return (model, version, " ".join(held.lower().split()), " ".join(scene.lower().split()))


class PairCache:
    """Answers by :func:`pair_key`, backed by a JSON-lines file (thread-safe appends)."""

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)
        self._answers: dict[tuple, Answer] = {}
        self._lock = threading.Lock()
        self.damaged = 0
        self._cut = False  # the file ends inside a line (a kill mid-write)
        if os.path.isdir(self.path):
            raise ValueError(f"cache {self.path!r} is a directory, expected a file")
        if os.path.exists(self.path):
            with open(self.path, encoding="utf-8", errors="replace") as f:
                for line in f:
                    try:
                        doc = json.loads(line)
                        key = tuple(doc["key"])
                        answer = Answer(int(doc["rating"]), doc.get("hazard"), doc["rationale"])
                    except (ValueError, KeyError, TypeError):
                        self.damaged += 1
                        continue
                    if len(key) == 4 and 1 <= answer.rating <= 5:
                        self._answers[key] = answer
            with open(self.path, "rb") as f:
                f.seek(0, os.SEEK_END)
                if f.tell():
                    f.seek(-1, os.SEEK_END)
                    self._cut = f.read(1) != b"\n"
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)

    def __len__(self) -> int:
        return len(self._answers)

    def get(self, key: tuple) -> Answer | None:
        return self._answers.get(key)

    def put_many(self, items: list[tuple[tuple, Answer]]) -> None:
        """Record answers; they are on disk (flushed and synced) when this returns."""
        if not items:
            return
        lines = "".join(
            json.dumps(
                {"key": list(k), "rating": a.rating, "hazard": a.hazard, "rationale": a.rationale}
            )
            + "\n"
            for k, a in items
        )
        with self._lock:
            with open(self.path, "a", encoding="utf-8") as f:
                f.write(("\n" if self._cut else "") + lines)
                self._cut = False
                f.flush()
                os.fsync(f.fileno())
            self._answers.update(items)
