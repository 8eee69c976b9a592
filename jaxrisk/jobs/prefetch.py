"""A bounded prefetching loader: recordings opened, hashed and decoded ahead of the compute.

``workers`` threads each take the next recording (in order), open it, and decode its
chunks into a queue of at most ``ahead`` chunks; the consumer takes recordings in the
same order and scores each chunk while the threads decode the next ones. Decoding (PNG,
video, bag messages) and hashing release the GIL, as does the compiled scoring program, so
they overlap. At most ``workers + 1`` recordings are open at a time and at most ``ahead``
decoded chunks wait per recording: memory stays bounded however long the dataset is.

A recording that fails to open or decode is handed over as a failure (its exception),
not raised in the thread: the consumer reports it and goes on with the next.

A thread pool fits here better than a dataset library's loader (such as grain's): a
recording is a stream of unknown length decoded in order, not records read at random.
"""

import queue
import threading
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

_END = object()


@dataclass
class Loaded:
    """One recording as the loader hands it over.

    Attributes:
        item: what was loaded (a manifest entry).
        value: what ``open_item`` returned (None if it failed).
        error: the exception opening it raised, else None.
        seconds: time spent opening (and hashing) it.
    """

    item: object
    value: object = None
    error: BaseException | None = None
    seconds: float = 0.0
    _chunks: queue.Queue = field(default_factory=lambda: queue.Queue(), repr=False)
    _cancel: threading.Event = field(default_factory=threading.Event, repr=False)
    _release: Callable[[], None] | None = field(default=None, repr=False)
    decode_failed: bool = False  # set when :meth:`chunks` raised what decoding raised

    def chunks(self) -> Iterator:
        """The decoded chunks in order; raises what decoding raised, where it did."""
        while True:
            part = self._chunks.get()
            if part is _END:
                return
            if isinstance(part, BaseException):
                self.decode_failed = True
                raise part
            yield part

    def close(self) -> None:
        """Done with this recording: its decoding stops and its room goes to the next one
        (call it once the recording is scored; idempotent)."""
        self._cancel.set()
        release, self._release = self._release, None
        if release is not None:
            release()


class Prefetcher:
    """Iterate :class:`Loaded` recordings in order, opened and decoded ahead (module doc).

    Each :class:`Loaded` must be closed when its consumer is done with it (``with``-free:
    :meth:`Loaded.close`); several consumer threads may iterate one prefetcher together
    (:meth:`take`).

    Args:
        items: what to load, in order.
        open_item: ``item -> value`` (opening, hashing; runs in a loader thread).
        decode: ``value -> iterable of chunks`` (runs in a loader thread).
        workers: loader threads.
        ahead: decoded chunks that may wait per recording.
        consumers: threads scoring recordings at the same time.
    """

    def __init__(
        self,
        items: list,
        open_item: Callable[[object], object],
        decode: Callable[[object], Iterable],
        *,
        workers: int = 1,
        ahead: int = 2,
        consumers: int = 1,
    ):
        import time

        self._time = time.perf_counter
        self.items, self.open_item, self.decode = list(items), open_item, decode
        self.workers, self.ahead = max(1, workers), max(1, ahead)
        self._slots: dict[int, Loaded] = {}
        self._ready = threading.Condition()
        self._next = 0
        self._order = threading.Lock()
        # recordings open at a time: one per loader and one per consumer
        self._room = threading.Semaphore(self.workers + max(1, consumers))
        self._taken = 0
        self._take = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    def _put(self, loaded: Loaded, part) -> bool:
        while not (self._stop.is_set() or loaded._cancel.is_set()):
            try:
                loaded._chunks.put(part, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _work(self) -> None:
        while not self._stop.is_set():
            with self._order:  # room is taken in item order: no later item can starve it
                while not self._room.acquire(timeout=0.1):
                    if self._stop.is_set():
                        return
                i = self._next
                self._next += 1
            if i >= len(self.items):
                self._room.release()
                return
            loaded = Loaded(self.items[i], _chunks=queue.Queue(self.ahead))
            loaded._release = self._room.release
            start = self._time()
            try:
                loaded.value = self.open_item(loaded.item)
            except Exception as err:  # handed to the consumer, reported there
                loaded.error = err
            loaded.seconds = self._time() - start
            with self._ready:
                self._slots[i] = loaded
                self._ready.notify_all()
            if loaded.error is not None:
                self._put(loaded, _END)
                continue
            try:
                for part in self.decode(loaded.value):
                    if not self._put(loaded, part):
                        break
                else:
                    self._put(loaded, _END)
            except Exception as err:
                self._put(loaded, err)

    def start(self) -> "Prefetcher":
        """Start the loader threads (once)."""
        if not self._threads:
            self._threads = [
                threading.Thread(target=self._work, name=f"jaxrisk-loader-{k}", daemon=True)
                for k in range(min(self.workers, len(self.items)))
            ]
            for t in self._threads:
                t.start()
        return self

    def take(self) -> Loaded | None:
        """The next recording in order (waiting for it), or None when all are taken."""
        with self._take:
            i = self._taken
            if i >= len(self.items):
                return None
            self._taken += 1
        with self._ready:
            while i not in self._slots:
                self._ready.wait(0.1)
            return self._slots.pop(i)

    def __iter__(self) -> Iterator[Loaded]:
        """One consumer: each recording closed when the next is asked for."""
        self.start()
        try:
            while (loaded := self.take()) is not None:
                try:
                    yield loaded
                finally:
                    loaded.close()
        finally:
            self.stop()

    def stop(self) -> None:
        """Stop the loader threads (they finish the chunk in hand)."""
        self._stop.set()
        for t in self._threads:
            t.join(timeout=5)
