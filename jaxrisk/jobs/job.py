"""A dataset job: every recording of a manifest scored, resumably, one failure at a time.

Example::

    from jaxrisk.jobs.job import BatchOptions, run_batch
    from jaxrisk.jobs.manifest import read_manifest

    rgbd = RGBDScorer(DINOv3.from_pretrained(hub_id), load_bundle("B"), ScoreConfig("depth"))
    summary = run_batch(rgbd, held_objects(rgbd.scorer.bundle, names=["solo cup"]),
                        read_manifest("recordings.txt"), "scores/", BatchOptions(chunk=16))
    summary["merged"]["failed"]          # recordings that failed, with their errors

Each recording is streamed in chunks (:mod:`jaxrisk.jobs.stream`) while the next ones
are opened, hashed and decoded (:mod:`jaxrisk.jobs.prefetch`), and its outputs land in
``recordings/<name>/`` in one swap (:mod:`jaxrisk.jobs.folder`). A recording that
fails is recorded in ``failed/`` and the job goes on; a rerun skips what is done (after
checking hashes) and redoes the rest; at the end one merged table is written
(:mod:`jaxrisk.jobs.merge`). With several processes (``process_index`` of
``process_count``; :mod:`jaxrisk.cli.distributed`), each takes every ``count``-th
recording and process 0 writes the merged table once all are done.
"""

import logging
import os
import threading
import time
from collections.abc import Callable

from jaxrisk.jobs import folder as records
from jaxrisk.jobs.digests import folder_hashes
from jaxrisk.jobs.inputs import BatchOptions, Streamed, on_device, open_entry
from jaxrisk.jobs.manifest import share
from jaxrisk.jobs.prefetch import Prefetcher
from jaxrisk.writers.atomic import atomic_directory, write_atomic, write_json

_LOG = logging.getLogger("jaxrisk.jobs")


def log_records(line: str, level: int = logging.INFO, **fields) -> None:
    """The default ``log`` of :func:`run_batch`: each line a record of the logger
    ``jaxrisk.jobs`` (failures as warnings; per-recording lines carry ``recording``,
    ``done``, ``todo``, ``frames``, ``frames_per_s``, ``left_s`` for ``--log-json``)."""
    _LOG.log(level, line, extra={"fields": fields} if fields else None)


def _say(log, line: str, level: int = logging.INFO, **fields) -> None:
    if log is log_records:
        log_records(line, level, **fields)
    else:
        log(line)


class _Job:
    def __init__(self, rgbd, held, out, options, index, count, log):
        from jaxrisk.writers.names import unique_names

        self.rgbd, self.held, self.out, self.options = rgbd, held, out, options
        self.index, self.count, self.log = index, count, log
        self.held_names = tuple(unique_names(list(held.names)))
        self.prefix = _prefix(index, count)
        self.lock = threading.RLock()
        self.stats = dict(
            process=index,
            count=count,
            scored=[],
            skipped=[],
            failed=[],
            frames=0,
            seconds=dict(open=0.0, waiting=0.0, first_call=0.0, score=0.0, write=0.0),
        )

    def score(self, rgbd, held, entry, loaded) -> dict:
        """Score one opened recording into its folder; the record written."""
        opened, chunks = loaded.value, loaded.chunks()
        from jaxrisk.jobs.stream import score_recordings
        from jaxrisk.writers.recording_outputs import RecordingOutputs, value_plots
        from jaxrisk.writers.results import recordings_csv

        o, source = self.options, Streamed(opened.source, chunks)
        with atomic_directory(
            records.recording_dir(self.out, entry.name), marker="record.json", what="recording"
        ) as tmp:
            outputs = RecordingOutputs(
                tmp,
                [source],
                self.held_names,
                self.rgbd.scorer.bundle,
                pictures=o.pictures,
                every=o.every,
                video=o.video,
                ply=o.ply,
            )
            rerun = self._rerun(tmp, source, entry)
            try:
                on_chunk = outputs.on_chunk if rerun is None else rerun.chain(outputs.on_chunk)
                scores = score_recordings(
                    rgbd,
                    [source],
                    held,
                    chunk=o.chunk,
                    positions=[opened.positions],
                    progress=False,
                    on_chunk=on_chunk,
                )
            except BaseException:
                if rerun is not None:
                    rerun.log.discard()
                raise
            finally:
                outputs.close()
            start = time.perf_counter()
            scores.names = [entry.name]
            if rerun is not None:
                rerun.finish(scores)
                rerun.log.close()
            write_atomic(os.path.join(tmp, "values.csv"), recordings_csv(scores, self.held_names))
            if o.plots:
                value_plots(tmp, scores, self.held_names)
            record = self._record(entry, opened, scores)
            record["outputs"] = folder_hashes(tmp)
            record["timings"]["open"] = round(loaded.seconds, 4)
            record["timings"]["write"] = round(time.perf_counter() - start, 4)  # record.json aside
            write_json(os.path.join(tmp, "record.json"), record)
        return record

    def _rerun(self, folder: str, source, entry):
        """``rerun.rrd`` of this recording (a ChunkLogger), or None."""
        if not self.options.rerun:
            return None
        from jaxrisk.writers.rerun_log import ChunkLogger, RerunLog

        log = RerunLog(os.path.join(folder, "rerun.rrd"), self.rgbd.scorer.bundle, self.held_names)
        return ChunkLogger(log, [source], [entry.name])

    def _record(self, entry, opened, scores) -> dict:
        from jaxrisk.writers.results import file_value

        s = opened.source
        trajectory = []
        for k, held in enumerate(self.held_names):
            risk, ok = file_value(scores.trajectory_values[0, k], scores.trajectory_valid[0, k])
            trajectory.append(dict(held=held, risk=risk, valid=ok))
        tm = scores.timings
        return dict(
            key=self.key,
            name=entry.name,
            path=entry.path,
            options=entry.options,
            fingerprint=opened.fingerprint,
            kind=s.kind,
            frames=len(s),
            size=list(s.size),
            intrinsics=None if s.intrinsics is None else [float(x) for x in s.intrinsics],
            conventions=s.conventions,
            dropped=len(s.dropped),
            dropped_frames=s.dropped[:100],
            trajectory=trajectory,
            process=self.index,
            timings=dict(
                waiting=round(tm["read"], 4),
                first_call=round(tm["first call"], 4),
                score=round(tm["score"], 4),
            ),
            finished=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        )

    def fail(self, entry, stage: str, err: Exception) -> None:
        try:
            doc = records.write_failure(self.out, entry, stage, err, self.index)
        except OSError as unwritten:  # the recording's own failure: the job goes on
            doc = records.failure_document(entry, stage, err, self.index)
            _say(
                self.log,
                f"{self.prefix}{entry.name}: its failure record could not be written "
                f"({unwritten.strerror or unwritten}); it is in the summary",
                logging.WARNING,
                recording=entry.name,
            )
        with self.lock:
            self.stats["failed"].append(doc)
            _say(
                self.log,
                f"{self.prefix}{entry.name}: FAILED ({stage}): {doc['error']}",
                logging.WARNING,
                recording=entry.name,
                stage=stage,
                error=doc["error"],
            )

    def _lane(self, loader: Prefetcher, rgbd, held, todo: int, start: float) -> None:
        """Score recordings from ``loader`` with one device's scorer until none are left."""
        seconds = self.stats["seconds"]
        while (loaded := loader.take()) is not None:
            entry = loaded.item
            try:
                if loaded.error is not None:
                    self.fail(entry, "open", loaded.error)
                    continue
                try:
                    record = self.score(rgbd, held, entry, loaded)
                except Exception as err:  # isolated: reported, the job goes on
                    self.fail(entry, "decode" if loaded.decode_failed else "score", err)
                    continue
            finally:
                loaded.close()
            records.clear_failure(self.out, entry.name)
            with self.lock:
                for k, v in record["timings"].items():
                    seconds[k] += v
                self.stats["scored"].append(entry.name)
                self.stats["frames"] += record["frames"]
                n = len(self.stats["scored"]) + len(self.stats["failed"])
                wall = time.perf_counter() - start
                rate, left = self.stats["frames"] / wall, wall / n * (todo - n)
                _say(
                    self.log,
                    f"{self.prefix}[{n}/{todo}] {entry.name}: {record['frames']} frames; "
                    f"{rate:.1f} frames/s overall, ~{left:.0f} s left",
                    recording=entry.name,
                    done=n,
                    todo=todo,
                    frames=record["frames"],
                    frames_per_s=round(rate, 3),
                    left_s=round(left, 1),
                    process=self.index,
                )

    def run(self, todo: list, key: str, devices: list) -> None:
        """Score ``todo``: one lane (thread) per device, fed by one prefetching loader."""
        self.key, o, start = key, self.options, time.perf_counter()
        loader = Prefetcher(
            todo,
            lambda e: open_entry(
                e, o, self.rgbd.scorer.config.distance, getattr(self.rgbd, "inputs", "rgb")
            ),
            lambda opened: opened.source.chunks(o.chunk),
            workers=o.loaders,
            ahead=o.ahead,
            consumers=len(devices),
        ).start()
        lanes = [on_device(self.rgbd, self.held, d) for d in devices]
        errors: list[BaseException] = []

        def lane(k: int) -> None:
            try:
                self._lane(loader, *lanes[k], len(todo), start)
            except BaseException as err:  # raised in the main thread below
                errors.append(err)

        try:
            if len(lanes) == 1:
                self._lane(loader, *lanes[0], len(todo), start)
            else:
                threads = [
                    threading.Thread(target=lane, args=(k,), daemon=True) for k in range(len(lanes))
                ]
                for t in threads:
                    t.start()
                for t in threads:
                    t.join()
                if errors:
                    raise errors[0]
        finally:
            loader.stop()
        self.stats["wall"] = time.perf_counter() - start


def _devices(n: int | None) -> list:
    import jax

    local = jax.local_devices()
    if n is not None and not 1 <= n <= len(local):
        raise ValueError(f"devices must be 1 … {len(local)} (this process's devices), got {n}")
    local = local[: n or len(local)]
    return [None] if len(local) == 1 else local


def run_batch(
    rgbd,
    held,
    entries: list,
    out: str,
    options: BatchOptions | None = None,
    *,
    process_index: int = 0,
    process_count: int = 1,
    sync: Callable[[str], None] | None = None,
    restart: bool = False,
    devices: int | None = None,
    log: Callable[[str], None] | None = log_records,
    rerun: str | None = None,
) -> dict:
    """Score every recording of ``entries`` into the job folder ``out`` (module docstring).

    Args:
        rgbd: a :class:`jaxrisk.RGBDScorer`.
        held: :class:`jaxrisk.HeldObjects`.
        entries: :class:`jaxrisk.jobs.manifest.ManifestEntry` list (the whole manifest, in
            every process).
        out: the job folder.
        options: :class:`BatchOptions`.
        process_index, process_count: this process's share (every ``count``-th recording).
        sync: a barrier across the processes, called with a name once the job folder is
            prepared (None: one process); the end waits for every process's report in
            ``processes/`` instead.
        restart: discard the results of a job with other settings in ``out``.
        devices: how many of this process's local devices score recordings side by side
            (one thread each; default all).
        rerun: with ``options.rerun``, the ``.rrd`` file the recordings' Rerun logs are
            merged into at the end (process 0).
        log: where progress lines go: :func:`log_records` (the default: records of the
            logger ``jaxrisk.jobs``, shown as your logging configuration says), any
            ``log(line)`` callable, or None (nowhere).

    Returns:
        This process's counts and timings; with ``"merged"`` (the merged summary) in
        process 0.
    """
    from jaxrisk.jobs.merge import merge_job

    options = options or BatchOptions()
    log = log or (lambda line: None)
    sync = sync or (lambda name: None)
    out = os.path.abspath(out)
    mine = share(entries, process_index, process_count)
    settings = records.job_settings(rgbd, held, options)
    held_lock = records.lock(out, process_index)  # one run per process at a time
    try:
        if process_index == 0:
            doc = records.prepare_job(out, settings, entries, restart=restart)
        sync("jaxrisk-batch-prepared")
        try:
            if process_index != 0:
                doc = records.check_job(out, records.settings_key(settings), entries)
            stats = _run_share(
                rgbd,
                held,
                out,
                options,
                mine,
                doc["key"],
                devices,
                log,
                process_index,
                process_count,
            )
        except Exception as err:  # tell the others, who wait for every report, then stop
            run = records.job_run(out)
            if process_count > 1 and run is not None:
                records.error_report(out, process_index, process_count, run, err)
            raise
        stats["run"] = doc["run"]
        records.report(out, stats)
    finally:
        held_lock.close()
    if process_count > 1:  # every share done (or stopped) before the merge; on the file
        # system, not in a collective, which would sit for as long as the slowest share
        stopped = [
            r for r in records.wait_for_processes(out, process_count, doc["run"]) if r.get("error")
        ]
        for r in stopped:
            _say(
                log,
                f"{_prefix(process_index, process_count)}process {r['process']} stopped: "
                f"{r['error']}",
                logging.WARNING,
            )
    if process_index == 0:
        stats = dict(stats, merged=merge_job(out, entries, doc["key"], process_count))
        if rerun is not None and options.rerun:
            stats["rerun"] = _merge_rerun(out, entries, rerun)
        stats["report"] = _write_report(out, log)
    return stats


def _write_report(out: str, log) -> str | None:
    """``report.html`` of the job (a failure to write it is reported, the job stands)."""
    from jaxrisk.jobs.report_page import write_job_report

    try:
        return write_job_report(out)
    except (OSError, ValueError, KeyError) as err:
        _say(log, f"report.html not written: {err}", logging.WARNING)
        return None


def _merge_rerun(out: str, entries: list, path: str) -> str | None:
    """Every finished recording's ``rerun.rrd`` (manifest order) as one file ``path``."""
    from jaxrisk.writers.rerun_log import merge_rrd

    parts = [os.path.join(records.recording_dir(out, e.name), "rerun.rrd") for e in entries]
    parts = [p for p in parts if os.path.isfile(p)]
    return merge_rrd(parts, path) if parts else None


def _prefix(index: int, count: int) -> str:
    return f"[process {index}/{count}] " if count > 1 else ""


def _run_share(rgbd, held, out, options, mine, key, devices, log, index, count) -> dict:
    job = _Job(rgbd, held, out, options, index, count, log)
    todo = []
    for entry in mine:
        why = records.unfinished(out, entry, key)
        if why is None:
            job.stats["skipped"].append(entry.name)
        else:
            todo.append(entry)
            if why != "not scored yet":
                _say(log, f"{job.prefix}{entry.name}: redo ({why})")
    _say(
        log,
        f"{job.prefix}{len(mine)} recordings: {len(job.stats['skipped'])} done earlier "
        f"(checked), {len(todo)} to score",
    )
    job.run(todo, key, _devices(devices))
    return job.stats
