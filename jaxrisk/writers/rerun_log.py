"""A run as a Rerun recording (``.rrd``): frames, risk images, maps, rollouts and values on
one timeline, for the Rerun viewer (``pip install 'jaxrisk[rerun]'``; ``rerun FILE.rrd``).

Entities (``<rec>``: a recording's or rollout's name; ``<held>``: a held object's key):

=====================================  =========================================================
``<rec>/camera``                       ``Pinhole`` (the depth image's intrinsics)
``<rec>/camera/rgb``                   the colour frame
``<rec>/camera/depth``                 ``DepthImage`` in metres (invalid: 0)
``<rec>/camera/risk/<held>``           the pixel risk in turbo colours (no depth: grey)
``<rec>/camera/reason/<held>``         ``SegmentationImage`` of hazard reasons
``<rec>/camera/category``              ``SegmentationImage`` of scene categories
``<rec>/held/<held>``                  the held object's position (``<rec>`` is the camera
                                       frame: x right, y down, z forward), per frame
``<rec>/held_path``                    the held object's path over the recording (camera frame)
``<rec>/values/<held>``                the frame value (``Scalars``; not logged where invalid)
``<rec>/trajectory/<held>``            the trajectory value (static ``Scalars``)
``world/map/<held>``                   scene points coloured by their risk at contact, radius
                                       the α-ball radius (never-safe points: the range D)
``world/held/<held>``                  the held object's path (``LineStrips3D``)
``world/rollouts/<held>``              candidate rollouts, coloured by their value
``world/plan/<held>``                  the chosen plan (``LineStrips3D``, and its waypoints;
                                       ``…/risk``: the map's value at each, timeline ``step``)
``world/line/<held>``                  ``plan``: the straight line it is compared with
=====================================  =========================================================

Timelines: ``frame`` (the frame number) and ``time`` (seconds, where the recording has
stamps). The names and colours of reasons and categories are ``AnnotationContext`` s logged
once (static) on ``<rec>/camera/reason`` and ``<rec>/camera/category``: class 0 is "no
depth", reasons and categories follow their special ids (see :data:`REASON_OFFSET`).

The file is written to a temporary sibling and renamed into place by :meth:`RerunLog.close`:
an interrupted run leaves the previous file (or none), never a truncated one.
"""

import os

import numpy as np

from jaxrisk.core.prior import MISSING_PAIR, NO_REASON, UNKNOWN_OBJECT
from jaxrisk.readers.rerun_file import rerun_module
from jaxrisk.writers.atomic import hold_in_flight, release_in_flight
from jaxrisk.writers.names import file_name, unique_names
from jaxrisk.writers.pictures import NO_DEPTH, hue

NO_DEPTH_CLASS = 0
# reason r → class r + REASON_OFFSET; the special reasons (−1, −2, −3) → 3, 2, 1
REASON_OFFSET = 4
# category c → class c + CATEGORY_OFFSET; unknown (−1) → 1
CATEGORY_OFFSET = 2
_SPECIAL_REASONS = {
    NO_REASON: ("no reason given", (128, 128, 128)),
    MISSING_PAIR: ("pair not rated", (255, 255, 255)),
    UNKNOWN_OBJECT: ("unknown object", (0, 0, 0)),
}


def entity_name(name: str) -> str:
    """A recording's name as an entity path: each ``/``-separated part made file-safe
    (``kitchen/take 1`` → ``kitchen/take_1``: a dataset root's recordings nest)."""
    return "/".join(file_name(part) for part in str(name).split("/") if part) or "x"


def check_rrd_path(path: str, option: str = "--rerun") -> str:
    """``path`` checked before any work: an ``.rrd`` file name in a writable folder, not a
    folder itself (ValueError / PermissionError naming ``option``); rerun importable."""
    path = os.fspath(path)
    if not path.endswith(".rrd"):
        raise ValueError(f"{option} {path!r}: expected a file name ending in .rrd")
    if os.path.isdir(path):
        raise ValueError(f"{option} {path!r} is a directory; give a file name ending in .rrd")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise FileNotFoundError(f"{option} {path!r}: no folder {parent!r}")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PermissionError(f"{option} {path!r}: the folder {parent!r} is not writable")
    rerun_module()
    return path


def reason_classes(ids: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Reason ids ``[...]`` (−3…R−1) → Rerun class ids (``uint16``; no depth: 0)."""
    ids = np.asarray(ids, np.int64)
    cls = np.where(ids >= 0, ids + REASON_OFFSET, REASON_OFFSET + ids)  # −1→3, −2→2, −3→1
    return np.where(np.asarray(valid, bool), cls, NO_DEPTH_CLASS).astype(np.uint16)


def category_classes(ids: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Category ids ``[...]`` (−1…C−1) → Rerun class ids (``uint16``; no depth: 0)."""
    ids = np.asarray(ids, np.int64)
    cls = np.where(ids >= 0, ids + CATEGORY_OFFSET, 1)
    return np.where(np.asarray(valid, bool), cls, NO_DEPTH_CLASS).astype(np.uint16)


def risk_colours(risk: np.ndarray) -> np.ndarray:
    """Risk in [0, 1] ``[...]`` → turbo RGB ``uint8 [..., 3]`` (non-finite: grey)."""
    from jaxrisk.writers.media import colorize

    risk = np.asarray(risk, np.float32)
    flat = risk.reshape(1, -1)
    out = colorize(np.nan_to_num(flat, nan=0.0), np.isfinite(flat))
    return out.reshape(*risk.shape, 3)


class RerunLog:
    """A Rerun recording being written (module docstring); a context manager.

    Args:
        path: the ``.rrd`` file.
        bundle: the model bundle (reason and category names and colours).
        held_names: the held objects' names (entity keys are made file-safe and unique).
        application_id: the Rerun application id.
    """

    def __init__(self, path, bundle, held_names, application_id: str = "jaxrisk"):
        rr = rerun_module()
        self.rr, self.file = rr, os.fspath(path)
        self.held = unique_names([file_name(h) for h in held_names])
        self._reasons = bundle.risk_lut.reasons
        self._reason_colours = bundle.risk_lut.colours()
        self._categories = bundle.categories
        self._tmp = f"{self.file}.tmp-{os.getpid()}"
        self.stream = rr.RecordingStream(application_id)
        hold_in_flight(self._tmp)  # an interrupted run that ends at once removes it
        self.stream.save(self._tmp)
        self._contexts: set[str] = set()
        self._closed = False

    # --- annotation contexts -------------------------------------------------------------
    def _context(self, entity: str, kind: str) -> None:
        if entity in self._contexts:
            return
        self._contexts.add(entity)
        rr = self.rr
        if kind == "reason":
            infos = [(NO_DEPTH_CLASS, "no depth", NO_DEPTH)]
            for rid, (name, colour) in _SPECIAL_REASONS.items():
                infos.append((REASON_OFFSET + rid, name, colour))
            for i, name in enumerate(self._reasons):
                infos.append((i + REASON_OFFSET, name, tuple(self._reason_colours[i])))
        else:
            infos = [(NO_DEPTH_CLASS, "no depth", NO_DEPTH), (1, "unknown object", (0, 0, 0))]
            for i, name in enumerate(self._categories):
                infos.append((i + CATEGORY_OFFSET, name, hue(i)))
        context = rr.AnnotationContext(
            [rr.AnnotationInfo(id=i, label=name, color=colour) for i, name, colour in infos]
        )
        self.stream.log(entity, context, static=True)

    def _time(self, number: int, stamp: float | None) -> None:
        self.stream.set_time("frame", sequence=int(number))
        if stamp is not None and np.isfinite(stamp):
            self.stream.set_time("time", duration=float(stamp))

    # --- frames --------------------------------------------------------------------------
    def frame(
        self,
        rec: str,
        number: int,
        stamp: float | None = None,
        *,
        rgb=None,
        depth=None,
        intrinsics=None,
        risk=None,
        valid=None,
        reason=None,
        category=None,
        values=None,
        values_valid=None,
        held_position=None,
    ) -> None:
        """One frame of recording ``rec``.

        Args:
            rec: the recording's (or rollout's) name.
            number, stamp: the frame number and time (s; None/NaN: none).
            rgb: ``uint8 [H, W, 3]``; depth: ``[Hd, Wd]`` metres (NaN: invalid).
            intrinsics: ``[4]`` fx, fy, cx, cy of the depth image.
            risk, valid, reason: ``[m, Hd, Wd]`` per held object (the scorer's images).
            category: ``[Hd, Wd]`` scene category ids.
            values, values_valid: ``[m]`` frame values and whether each is valid.
            held_position: ``[m, 3]`` or ``[3]`` camera-frame positions (NaN: unknown).
        """
        rr, log = self.rr, self.stream.log
        base = f"{entity_name(rec)}/camera"
        self._time(number, stamp)
        if intrinsics is not None and depth is not None:
            fx, fy, cx, cy = (float(v) for v in np.asarray(intrinsics).reshape(-1)[:4])
            h, w = np.asarray(depth).shape[:2]
            log(
                base, rr.Pinhole(focal_length=[fx, fy], principal_point=[cx, cy], width=w, height=h)
            )
        if rgb is not None:
            log(f"{base}/rgb", rr.Image(np.ascontiguousarray(np.asarray(rgb, np.uint8))))
        if depth is not None:
            d = np.asarray(depth, np.float32)
            log(f"{base}/depth", rr.DepthImage(np.where(np.isfinite(d), d, 0.0), meter=1.0))
        if risk is not None:
            risk = np.asarray(risk, np.float32)
            ok = np.ones(risk.shape, bool) if valid is None else np.asarray(valid, bool)
            for k, held in enumerate(self.held):
                log(f"{base}/risk/{held}", rr.Image(risk_colours(np.where(ok[k], risk[k], np.nan))))
        if reason is not None:
            self._context(f"{base}/reason", "reason")
            ok = np.ones(np.shape(reason), bool) if valid is None else np.asarray(valid, bool)
            for k, held in enumerate(self.held):
                ids = reason_classes(np.asarray(reason)[k], ok[k])
                log(f"{base}/reason/{held}", rr.SegmentationImage(ids))
        if category is not None:
            self._context(f"{base}/category", "category")
            ok = np.ones(np.shape(category), bool) if valid is None else np.asarray(valid)[0]
            log(f"{base}/category", rr.SegmentationImage(category_classes(category, ok)))
        if held_position is not None:
            pos = np.asarray(held_position, np.float32).reshape(-1, 3)
            for k, held in enumerate(self.held[: len(pos)]):
                if np.all(np.isfinite(pos[k])):
                    log(f"{entity_name(rec)}/held/{held}", rr.Points3D(pos[k][None], radii=0.02))
        if values is not None:
            ok = np.ones(len(self.held), bool) if values_valid is None else values_valid
            for k, held in enumerate(self.held):
                v = float(np.asarray(values)[k])
                if bool(np.asarray(ok)[k]) and np.isfinite(v):
                    log(f"{entity_name(rec)}/values/{held}", rr.Scalars(v))

    def trajectory_values(self, rec: str, values, valid=None) -> None:
        """The trajectory value of ``rec`` per held object (``[m]``), static."""
        ok = np.ones(len(self.held), bool) if valid is None else np.asarray(valid, bool)
        for k, held in enumerate(self.held):
            v = float(np.asarray(values)[k])
            if ok[k] and np.isfinite(v):
                self.stream.log(
                    f"{entity_name(rec)}/trajectory/{held}", self.rr.Scalars(v), static=True
                )

    # --- the world: maps, paths, rollouts, plans ------------------------------------------
    def risk_map(self, rmap, alpha: float = 0.1, buffer=None) -> None:
        """The map's points per held object, coloured by their risk at contact, with their
        α-ball radii (never-safe points: the likelihood range D), static."""
        from jaxrisk.maps.fields import map_point_fields

        for k, held in enumerate(self.held[: rmap.m]):
            f = map_point_fields(rmap, held=k, alpha=alpha, buffer=buffer)
            radius = np.minimum(f["radius"], float(rmap.max_distance))
            self.stream.log(
                f"world/map/{held}",
                self.rr.Points3D(f["points"], colors=risk_colours(f["risk"]), radii=radius),
                static=True,
            )

    def path(self, kind: str, positions, held: int = 0, values=None) -> None:
        """Paths ``[T, 3]`` or ``[N, T, 3]`` under ``world/<kind>/<held>`` (``held``,
        ``rollouts``, ``plan``), static; ``values [N]`` colour them (turbo)."""
        pos = np.asarray(positions, np.float32)
        strips = pos[None] if pos.ndim == 2 else pos
        keep = np.all(np.isfinite(strips), axis=(1, 2))
        colours = None
        if values is not None:
            colours = risk_colours(np.clip(np.asarray(values, np.float32), 0.0, 1.0))[keep]
        entity = f"world/{kind}/{self.held[held]}"
        rr = self.rr
        self.stream.log(entity, rr.LineStrips3D(list(strips[keep]), colors=colours), static=True)
        if kind == "plan":
            self.stream.log(f"{entity}/waypoints", rr.Points3D(strips[0], radii=0.01), static=True)

    def observation(self, obs: dict, rec: str = "observation") -> None:
        """An observation (``features``, ``depth [t, H, W]``, ``intrinsics``, optional
        ``rgb``, ``poses [t, 4, 4]`` camera to world): its frames under ``<rec>`` on the
        ``frame`` timeline, each placed in the world by its pose (``Transform3D``)."""
        rr = self.rr
        poses, rgb = obs.get("poses"), obs.get("rgb")
        for f in range(len(obs["depth"])):
            self._time(f, None)
            if poses is not None:
                pose = np.asarray(poses[f], np.float64)
                self.stream.log(
                    entity_name(rec),
                    rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]),
                )
            self.frame(
                rec,
                f,
                rgb=None if rgb is None else rgb[f],
                depth=obs["depth"][f],
                intrinsics=obs["intrinsics"],
            )

    def plan_values(self, values, valid=None, held: int = 0) -> None:
        """The map's value at each waypoint of the plan, on the ``step`` timeline."""
        ok = np.ones(len(values), bool) if valid is None else np.asarray(valid, bool)
        for n, v in enumerate(np.asarray(values, np.float64)):
            if ok[n] and np.isfinite(v):
                self.stream.set_time("step", sequence=n)
                self.stream.log(f"world/plan/{self.held[held]}/risk", self.rr.Scalars(float(v)))

    # --- the file ------------------------------------------------------------------------
    def close(self) -> str:
        """Flush and move the file into place; returns its path."""
        if not self._closed:
            self._closed = True
            self.stream.flush()
            self.stream.disconnect()
            os.replace(self._tmp, self.file)
            release_in_flight(self._tmp)
        return self.file

    def discard(self) -> None:
        """Stop without a file (the run failed): the temporary file is removed."""
        if not self._closed:
            self._closed = True
            self.stream.disconnect()
            if os.path.exists(self._tmp):
                os.remove(self._tmp)
            release_in_flight(self._tmp)

    def __enter__(self):
        return self

    def __exit__(self, kind, err, tb) -> None:
        if kind is None:
            self.close()
        else:
            self.discard()


class ChunkLogger:
    """Logs recordings as :func:`jaxrisk.jobs.stream.score_recordings` scores them: pass
    :meth:`on_chunk` as its ``on_chunk`` (the scorer's config with ``outputs="images"``
    for the risk images), then :meth:`finish` with its scores.

    Args:
        log: the open :class:`RerunLog`.
        sources: the recordings (their names, intrinsics and time stamps).
        names: their unique names (default: the sources' own).
    """

    def __init__(self, log: RerunLog, sources, names=None):
        self.log, self.sources = log, sources
        self.names = list(names) if names is not None else unique_names([s.name for s in sources])
        self._paths: list[list] = [[] for _ in sources]

    def on_chunk(self, i: int, chunk, result) -> None:
        """Every frame of ``chunk`` (source ``i``) with the scorer's ``result`` for it."""
        source, im = self.sources[i], _host_images(result.images)  # one transfer per chunk
        values = np.asarray(result.frame_values)[0]
        ok = np.asarray(result.frame_valid)[0]
        for j, number in enumerate(chunk.numbers):
            pos = None if chunk.held_position is None else np.asarray(chunk.held_position[j])
            self.log.frame(
                self.names[i],
                int(number),
                float(chunk.stamps[j]),
                rgb=None if chunk.rgb is None else chunk.rgb[j],
                depth=None if chunk.depth is None else chunk.depth[j],
                intrinsics=source.intrinsics,
                risk=None if im is None else im["risk"][0, j],
                valid=None if im is None else im["valid"][0, j],
                reason=None if im is None else im["reason"][0, j],
                category=None if im is None else im["category"][0, j],
                values=values[j],
                values_valid=ok[j],
                held_position=None if pos is None else np.broadcast_to(pos, (len(values[j]), 3)),
            )
            if pos is not None and np.all(np.isfinite(pos)):
                self._paths[i].append(pos)

    def chain(self, on_chunk):
        """``on_chunk`` followed by :meth:`on_chunk` (both called for each chunk)."""

        def both(i, chunk, result):
            on_chunk(i, chunk, result)
            self.on_chunk(i, chunk, result)

        return both

    def finish(self, scores) -> None:
        """Each recording's trajectory values and its held-object path (camera frame)."""
        for i, name in enumerate(self.names):
            self.log.trajectory_values(
                name, scores.trajectory_values[i], scores.trajectory_valid[i]
            )
            if len(self._paths[i]) > 1:
                path = np.stack(self._paths[i])
                self.log.stream.log(
                    f"{entity_name(name)}/held_path", self.log.rr.LineStrips3D([path]), static=True
                )


def _host_images(images) -> dict | None:
    """The scorer's risk images as NumPy arrays, copied from the device once."""
    if images is None:
        return None
    return {k: np.asarray(getattr(images, k)) for k in ("risk", "valid", "reason", "category")}


def log_result(
    log: RerunLog,
    names,
    result,
    *,
    rgb=None,
    depth=None,
    intrinsics=None,
    held_position=None,
) -> None:
    """A scored batch ``[b, t]`` (a :class:`jaxrisk.ScoreResult`, with images where it has
    them) as ``b`` recordings named ``names`` of ``t`` frames each.

    Args:
        log: the open :class:`RerunLog`.
        names: ``b`` names (e.g. ``rollout_0``).
        result: the scorer's result.
        rgb: ``[b, t, H, W, 3]`` or None; depth: ``[b, t, Hd, Wd]`` metres or None.
        intrinsics: ``[4]``, ``[b, 4]`` or ``[b, t, 4]`` or None.
        held_position: ``[b, t, m, 3]`` camera-frame positions or None.
    """
    values = np.asarray(result.frame_values)
    ok = np.asarray(result.frame_valid)
    im = _host_images(result.images)
    k = None if intrinsics is None else np.asarray(intrinsics, np.float32)
    for i, name in enumerate(names):
        for f in range(values.shape[1]):
            kk = None if k is None else k if k.ndim == 1 else k[i] if k.ndim == 2 else k[i, f]
            log.frame(
                name,
                f,
                rgb=None if rgb is None else np.asarray(rgb[i, f]),
                depth=None if depth is None else np.asarray(depth[i, f]),
                intrinsics=kk,
                risk=None if im is None else im["risk"][i, f],
                valid=None if im is None else im["valid"][i, f],
                reason=None if im is None else im["reason"][i, f],
                category=None if im is None else im["category"][i, f],
                values=values[i, f],
                values_valid=ok[i, f],
                held_position=None if held_position is None else np.asarray(held_position[i, f]),
            )
        log.trajectory_values(
            name, np.asarray(result.trajectory_values)[i], np.asarray(result.trajectory_valid)[i]
        )


def merge_rrd(paths, out, application_id: str = "jaxrisk") -> str:
    """The ``.rrd`` files ``paths`` as one recording ``out`` (written to a temporary sibling
    and renamed into place); returns ``out``."""
    import uuid

    rerun_module()
    from rerun.chunk import LazyChunkStream, RrdReader

    out = os.fspath(out)
    tmp = f"{out}.tmp-{os.getpid()}"
    streams = [RrdReader(os.fspath(p)).store().stream() for p in paths]
    hold_in_flight(tmp)  # an interrupted process that ends at once removes it
    try:
        merged = LazyChunkStream.merge(*streams) if len(streams) > 1 else streams[0]
        merged.write_rrd(tmp, application_id=application_id, recording_id=str(uuid.uuid4()))
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
        release_in_flight(tmp)
    return out
