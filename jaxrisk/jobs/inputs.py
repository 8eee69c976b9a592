"""What a dataset job reads: its options, each recording opened (inputs hashed first),
and the scorer copied onto each local device."""

from dataclasses import asdict, dataclass

from jaxrisk.jobs.digests import fingerprint


@dataclass(frozen=True)
class BatchOptions:
    """How a dataset job reads and what it writes.

    Attributes:
        chunk: frames per compiled call.
        pictures, every, video, ply: per-recording pictures (every N-th frame), MP4s and
            PLY frame numbers, as ``jaxrisk score``.
        plots: a value-curve PNG per recording and held object.
        rerun: a Rerun recording ``rerun.rrd`` per recording (merged at the end by
            :func:`jaxrisk.jobs.job.run_batch` ``rerun=FILE``).
        intrinsics, fps, depth_scale, tolerance, rgb_topic, depth_topic, info_topic: reading
            defaults for every recording (a manifest line's own keys win).
        loaders: loader threads; ahead: decoded chunks waiting per recording.
    """

    chunk: int = 16
    pictures: bool = False
    every: int = 1
    video: bool = False
    ply: tuple[int, ...] = ()
    plots: bool = False
    intrinsics: str | None = None
    fps: float | None = None
    depth_scale: float | None = None
    tolerance: float = 0.02
    rgb_topic: str | None = None
    depth_topic: str | None = None
    info_topic: str | None = None
    loaders: int = 1
    ahead: int = 2
    rerun: bool = False

    @property
    def needs_images(self) -> bool:
        """Pictures, videos or point clouds: colour frames needed."""
        return self.pictures or self.video or bool(self.ply)

    def outputs(self) -> dict:
        keys = ("pictures", "every", "video", "ply", "plots", "rerun")
        return {k: list(v) if k == "ply" else v for k, v in asdict(self).items() if k in keys}

    def reading(self) -> dict:
        keys = ("intrinsics", "fps", "depth_scale", "tolerance", "rgb_topic", "depth_topic")
        return {k: v for k, v in asdict(self).items() if k in (*keys, "info_topic")}


@dataclass
class Opened:
    """A recording opened by a loader thread: its source, held positions, fingerprint."""

    source: object
    positions: object
    fingerprint: dict


def open_entry(entry, options: BatchOptions, distance: str, inputs: str = "rgb") -> Opened:
    """Hash ``entry``'s inputs and open it (:func:`jaxrisk.readers.sources.open_recording`);
    ``inputs`` is the scorer's (``rgb``, or ``features`` for a :class:`GridScorer`)."""
    from jaxrisk.core.budget import check_frame_memory
    from jaxrisk.jobs.stream import check_scorable
    from jaxrisk.readers.observation import read_trajectory
    from jaxrisk.readers.sources import WithHeldMasks, open_recording

    get = entry.options.get
    prints = fingerprint(entry.inputs)
    source = open_recording(
        entry.path,
        intrinsics=get("intrinsics", options.intrinsics),
        depth=get("depth"),
        fps=get("fps", options.fps),
        depth_scale=get("depth_scale", options.depth_scale),
        tolerance=options.tolerance,
        rgb_topic=options.rgb_topic,
        depth_topic=options.depth_topic,
        info_topic=options.info_topic,
    )
    if "held_masks" in entry.options:
        source = WithHeldMasks(source, entry.options["held_masks"])
    positions = None
    if "held_trajectory" in entry.options:
        positions = read_trajectory(entry.options["held_trajectory"], source)
    check_scorable(source, distance, positions, inputs, rgb=options.needs_images)
    frames = options.chunk * (options.ahead * options.loaders + 1)  # decoded ahead + scored
    what = f"--chunk {options.chunk} × (--ahead {options.ahead} × --loaders {options.loaders} + 1)"
    check_frame_memory(what, frames, *source.size, 1, "a smaller --chunk, --ahead or --loaders")
    return Opened(source, positions, prints)


class Streamed:
    """A source whose chunks come from the loader (already decoded)."""

    def __init__(self, source, chunks):
        self._source, self._chunks = source, chunks

    def __getattr__(self, name):
        return getattr(self._source, name)

    def __len__(self) -> int:
        return len(self._source)

    def chunks(self, size: int, start: int = 0, stop: int | None = None):
        return self._chunks


def on_device(rgbd, held, device):
    """``(rgbd, held)`` with every array committed to ``device`` (None: as they are), so
    that the scoring program runs there."""
    import copy

    import jax

    if device is None:
        return rgbd, held
    lane = copy.copy(rgbd)
    if rgbd.backbone is not None:  # a GridScorer has none
        lane.backbone = jax.device_put(rgbd.backbone, device)
    lane.scorer = copy.copy(rgbd.scorer)
    lane.scorer.bundle = jax.device_put(rgbd.scorer.bundle, device)
    return lane, jax.device_put(held, device)


def carries_features(path: str) -> bool:
    """Whether the recording at ``path`` carries its own feature grid, checked without
    reading it: a project recording (``.npz`` with a ``feature_grid`` array, or a folder
    with ``feature_grid.npy``); no other kind does."""
    import os
    import zipfile

    from jaxrisk.readers.sources import recording_kind

    try:
        if recording_kind(path) != "project":
            return False
    except ValueError:
        return False
    if os.path.isdir(path):
        return os.path.isfile(os.path.join(path, "feature_grid.npy"))
    try:
        with zipfile.ZipFile(path) as z:
            return "feature_grid.npy" in z.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def without_features(entries: list):
    """The first manifest entry whose recording carries no feature grid (None: all do)."""
    return next((e for e in entries if not carries_features(e.path)), None)
