"""Frame sources: a recording of any kind, read lazily, a chunk of frames at a time.

Every reader in :mod:`jaxrisk.readers.sources` returns a :class:`FrameSource`: its length, frame
numbers, time stamps, intrinsics and documented conventions are known when it opens; the
pixels are read only when :meth:`FrameSource.chunks` reaches them, so a recording of any
length is scored in memory bounded by the chunk size.

The common form of a frame, whatever the container: RGB ``uint8 [H, W, 3]`` in RGB order;
depth ``float32 [H, W]`` in metres with **NaN where depth is invalid** (zero, negative,
non-finite, or masked out by the recording's own validity mask); time stamps in seconds
(NaN where the recording has none).
"""

import os
import re
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".npy")


@dataclass(frozen=True)
class Frame:
    """One frame in the common form (see the module docstring)."""

    number: int
    stamp: float
    rgb: np.ndarray | None
    depth: np.ndarray | None
    held_position: np.ndarray | None = None  # [3] camera frame, metres (NaN: unknown)
    features: np.ndarray | None = None  # [h, w, c] the recording's own feature grid


@dataclass(frozen=True)
class Chunk:
    """Consecutive frames stacked: ``numbers [n]``, ``stamps [n]``, ``rgb [n, H, W, 3]``,
    ``depth [n, H, W]``, ``held_position [n, 3]``, ``features [n, h, w, c]`` (each None
    where the source has none)."""

    numbers: np.ndarray
    stamps: np.ndarray
    rgb: np.ndarray | None
    depth: np.ndarray | None
    held_position: np.ndarray | None
    features: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.numbers)


IMPLAUSIBLE_DEPTH = 20.0  # metres: a median valid depth beyond this is a unit mix-up


DEPTH_SCALE_ADVICE = (
    "give --depth-scale (metres per stored unit, e.g. 0.001 for millimetres; 1 keeps far "
    "scenes as they are)"
)


def plausible_depth(depth: np.ndarray | None, where: str, advice: str = DEPTH_SCALE_ADVICE) -> None:
    """Refuse a depth image whose median valid depth is beyond ``IMPLAUSIBLE_DEPTH``.

    Millimetres read as metres put a table at 800 m, where every risk is "safe": a
    silently wrong result, so an error naming the option that states the unit.
    """
    if depth is None:
        return
    sample = np.asarray(depth)[::4, ::4]
    ok = sample[np.isfinite(sample) & (sample > 0)]
    if ok.size and (median := float(np.median(ok))) > IMPLAUSIBLE_DEPTH:
        raise ValueError(
            f"{where}: median valid depth {median:.4g} m is beyond {IMPLAUSIBLE_DEPTH:g} m — "
            f"millimetres read as metres? {advice[0].upper()}{advice[1:]}"
        )


@dataclass
class FrameSource:
    """A recording opened for reading (subclasses implement :meth:`_frames`).

    Attributes:
        path: what was opened.
        kind: the reader (``project``, ``authors-folder``, ``video``, ``ros2-bag``, ...).
        numbers: ``[t]`` frame numbers (file numbers, video positions, message order).
        stamps: ``[t]`` time stamps in seconds (NaN where unknown).
        size: ``(H, W)`` of the frames.
        intrinsics: ``[4]`` fx, fy, cx, cy in pixels of ``size`` (None where unknown).
        has_rgb, has_depth, has_held: which streams the recording carries.
        has_features: the recording carries its own feature grid per frame (a project
            recording's ``feature_grid``), so it can be scored without a backbone.
        conventions: depth unit and scale, invalid-depth rule, intrinsics source, pose
            convention, time base — as read, for the user to check.
        dropped: one line per frame that was left out (e.g. no depth within tolerance).
        label: the name outputs give the recording (default: from its path).
        depth_stated: the depth scale was given by the user (``depth_scale``): depth is
            then taken as it comes; otherwise a frame whose median valid depth is beyond
            ``IMPLAUSIBLE_DEPTH`` (20 m) is refused as a unit mix-up (millimetres stored
            as float metres), naming ``--depth-scale``.
    """

    path: str
    kind: str
    numbers: np.ndarray
    stamps: np.ndarray
    size: tuple[int, int]
    intrinsics: np.ndarray | None
    has_rgb: bool = True
    has_depth: bool = True
    has_held: bool = False
    has_features: bool = False
    conventions: dict = field(default_factory=dict)
    dropped: list = field(default_factory=list)
    depth_stated: bool = False
    label: str | None = None

    @property
    def name(self) -> str:
        """The recording's name: its ``label`` (a recording found under a dataset root is
        labelled by its folder below the root), else its file or folder name without
        extension."""
        if self.label:
            return self.label
        base = os.path.basename(os.path.normpath(self.path))
        return os.path.splitext(base)[0] if os.path.isfile(self.path) else base

    def __len__(self) -> int:
        return len(self.numbers)

    def _frames(self, start: int) -> Iterator[Frame]:
        raise NotImplementedError

    def frames(self, start: int = 0, stop: int | None = None) -> Iterator[Frame]:
        """Frames ``start ≤ i < stop`` in order, one at a time."""
        stop = len(self) if stop is None else min(stop, len(self))
        if not 0 <= start <= len(self):
            raise IndexError(f"{self.path}: start {start} outside [0, {len(self)}]")
        if start >= stop:
            return
        for i, frame in enumerate(self._frames(start), start):
            if i >= stop:
                break
            if not self.depth_stated:
                plausible_depth(frame.depth, f"{self.path}, frame {frame.number}")
            yield frame

    def chunks(self, size: int, start: int = 0, stop: int | None = None) -> Iterator[Chunk]:
        """Frames stacked ``size`` at a time (the last chunk may be shorter)."""
        if size < 1:
            raise ValueError(f"chunk size must be ≥ 1, got {size}")
        batch: list[Frame] = []
        for frame in self.frames(start, stop):
            batch.append(frame)
            if len(batch) == size:
                yield stack(batch)
                batch = []
        if batch:
            yield stack(batch)

    def read(self, start: int = 0, stop: int | None = None) -> Chunk:
        """Frames ``start ≤ i < stop`` as one chunk (for short recordings)."""
        frames = list(self.frames(start, stop))
        if not frames:
            raise ValueError(f"{self.path}: no frames in [{start}, {stop})")
        return stack(frames)

    def describe(self) -> str:
        """One line: kind, frames, size, streams, intrinsics."""
        streams = [s for s, on in (("rgb", self.has_rgb), ("depth", self.has_depth)) if on]
        if self.has_held:
            streams.append("held position")
        if self.has_features:
            streams.append("feature grid")
        k = "none" if self.intrinsics is None else ", ".join(f"{x:g}" for x in self.intrinsics)
        dropped = f", {len(self.dropped)} dropped" if self.dropped else ""
        return (
            f"{self.path}: {self.kind}, {len(self)} frames{dropped} of {self.size[0]}×"
            f"{self.size[1]} ({' + '.join(streams)}), intrinsics [{k}]"
        )


def stack(frames: list[Frame]) -> Chunk:
    """Frames → a :class:`Chunk`."""

    def get(name):
        parts = [getattr(f, name) for f in frames]
        return None if parts[0] is None else np.stack(parts)

    return Chunk(
        numbers=np.array([f.number for f in frames], np.int64),
        stamps=np.array([f.stamp for f in frames], np.float64),
        rgb=get("rgb"),
        depth=get("depth"),
        held_position=get("held_position"),
        features=get("features"),
    )


def depth_image(raw: np.ndarray, path: str) -> np.ndarray:
    """``raw`` as read from a depth file, checked: one channel of 16-bit (or wider)
    integers or floats. An 8-bit image (a picture of depth, not a measurement) or a colour
    image is refused naming the file, never read as millimetres."""
    if raw.ndim != 2 or raw.dtype.itemsize < 2 or raw.dtype == np.bool_ or raw.dtype.kind == "c":
        raise ValueError(
            f"{path}: depth is {raw.dtype} with shape {raw.shape}; expected one channel of "
            "16-bit millimetres or float metres (an 8-bit picture of depth cannot be scored)"
        )
    return raw


def common_depth(raw: np.ndarray, scale: float | None, valid: np.ndarray | None = None):
    """Raw depth → float32 metres with NaN where invalid.

    Args:
        raw: ``[H, W]`` depth as stored.
        scale: metres per stored unit (0.001 for millimetres); None: 0.001 for integer
            images, 1 for floats.
        valid: optional validity mask (False → NaN).
    """
    if scale is None:
        scale = 0.001 if np.issubdtype(raw.dtype, np.integer) else 1.0
    depth = raw.astype(np.float32) * np.float32(scale)
    bad = ~np.isfinite(depth) | (depth <= 0)
    if valid is not None:
        bad |= ~valid
    depth[bad] = np.nan
    return depth


_NUMBER = re.compile(r"(\d+)(?!.*\d)")


def numbered_files(
    folder: str, extensions: tuple[str, ...] = IMAGE_EXTENSIONS
) -> tuple[np.ndarray, list[str]]:
    """Frame files of ``folder`` by their numbers: ``(numbers [t], paths)`` in number order.

    The number is the last run of digits in a file's name (``000123.png``,
    ``frame_0007_depth.npy``). Hidden files and other extensions are ignored.

    Raises:
        ValueError: no frame files; a file without a number; two files with one number;
            two extensions; numbers not evenly spaced (a gap), each naming the files.
    """
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"no folder {folder!r}")
    names = [
        n
        for n in os.listdir(folder)
        if not n.startswith(".") and os.path.splitext(n)[1].lower() in extensions
    ]
    if not names:
        raise ValueError(f"{folder}: no frame files ({', '.join(extensions)})")
    exts = sorted({os.path.splitext(n)[1].lower() for n in names})
    if len(exts) > 1:
        eg = [next(n for n in sorted(names) if n.lower().endswith(e)) for e in exts]
        raise ValueError(
            f"{folder}: frame files of mixed types {exts} (e.g. {', '.join(eg)}): keep one"
        )
    by_number: dict[int, str] = {}
    for n in sorted(names):
        match = _NUMBER.search(os.path.splitext(n)[0])
        if match is None:
            raise ValueError(f"{folder}: frame file {n!r} has no frame number in its name")
        k = int(match.group(1))
        if k in by_number:
            raise ValueError(
                f"{folder}: files {by_number[k]!r} and {n!r} both have frame number {k}"
            )
        by_number[k] = n
    numbers = np.array(sorted(by_number), np.int64)
    if len(numbers) > 2:
        steps = np.diff(numbers)
        step = int(steps.min())
        gap = np.nonzero(steps != step)[0]
        if len(gap):
            i = int(gap[0])
            a, b = by_number[int(numbers[i])], by_number[int(numbers[i + 1])]
            raise ValueError(
                f"{folder}: frame numbers jump from {numbers[i]} ({a}) to {numbers[i + 1]} "
                f"({b}) where the step is {step}: {steps[i] // step - 1} frame(s) missing"
            )
    return numbers, [os.path.join(folder, by_number[int(k)]) for k in numbers]


def same_numbers(what: str, numbers: np.ndarray, other: str, others: np.ndarray) -> None:
    """Raise a ValueError naming the frames one folder has and the other lacks."""
    a, b = set(numbers.tolist()), set(others.tolist())
    if a == b:
        return
    only_a, only_b = sorted(a - b)[:5], sorted(b - a)[:5]
    parts = []
    if only_a:
        parts.append(f"frames {only_a} are in {what} but not {other}")
    if only_b:
        parts.append(f"frames {only_b} are in {other} but not {what}")
    raise ValueError("; ".join(parts))
