"""What a dataset job keeps on disk, and how a rerun tells done from to-do.

Layout of the job folder (``--out``)::

    job.json                      settings (their hash: the job key) and the manifest's list
    recordings/<name>/            one recording's outputs, swapped in whole when complete:
        values.csv                    recording, frame, time_s, held, risk, valid
        record.json                   input fingerprint, output hashes, trajectory values,
                                      timings (written last)
        frames/ video/ ply/           as ``jaxrisk score``, when asked for
    failed/<name>.json            why a recording failed (removed once it succeeds)
    processes/<id>.json           what each process did in its last run
    merged/                       the merged table, swapped in whole at the end

A recording is done when its ``record.json`` carries the job key, its manifest line is
unchanged, its inputs still have the recorded fingerprint and every output file still has
its recorded hash. Anything else is redone.
"""

import hashlib
import json
import os
import shutil
import time
import uuid

from jaxrisk.jobs.digests import intact, same_inputs, tree_sha256
from jaxrisk.readers.tables import read_json
from jaxrisk.writers.atomic import write_json

FORMAT = "jaxrisk-batch-1"
MARKER = "job.json"
LOCK = ".lock-"  # .lock-<process>: held while a process works in the job folder


def foreign(out: str) -> list[str]:
    """What in ``out`` is not the job's own (locks aside)."""
    return [n for n in os.listdir(out) if not n.startswith(LOCK)]


def job_settings(rgbd, held, options) -> dict:
    """Everything the values depend on: models (by content hash), held objects, scoring
    and reading options, the outputs asked for."""
    from jaxrisk import __version__

    grid = getattr(rgbd, "inputs", "rgb") == "features"
    settings = dict(
        format=FORMAT,
        jaxrisk=__version__,
        backbone=None if grid else tree_sha256(rgbd.backbone.params),
        backbone_config=None if grid else rgbd.backbone_config.to_dict(),
        dense=None if grid else repr(rgbd.dense),
        inputs="recordings' feature grids" if grid else "rgb",
        score=repr(rgbd.scorer.config),
        bundle=tree_sha256(rgbd.scorer.bundle),
        held=list(held.names),
        held_features=tree_sha256((held.features, held.category)),
        outputs=options.outputs(),
        reading=options.reading(),
    )
    return json.loads(json.dumps(settings))  # as job.json holds them (tuples as lists)


def settings_key(settings: dict) -> str:
    """The job key: a hash of :func:`job_settings`."""
    return _digest(settings)[:16]


def _differences(old: dict, new: dict) -> str:
    parts = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k), new.get(k)
        if a != b:
            hashed = isinstance(a, str) and len(a) == 64
            parts.append(f"{k} {'(other weights)' if hashed else f'{a!r} → {b!r}'}")
    return "; ".join(parts) or "the job key"


def _clear(out: str) -> None:
    for part in ("recordings", "failed", "processes", "merged", MARKER):
        path = os.path.join(out, part)
        if os.path.exists(path):
            aside = os.path.join(out, f".discarded-{uuid.uuid4().hex[:8]}")
            os.rename(path, aside)
    _sweep(out)


def _sweep(out: str) -> None:
    for name in os.listdir(out):
        if name.startswith(".discarded-"):
            path = os.path.join(out, name)
            shutil.rmtree(path) if os.path.isdir(path) else os.unlink(path)


def _listed(entries: list) -> list[dict]:
    return [dict(name=e.name, path=e.path, options=e.options) for e in entries]


def _digest(doc) -> str:
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def prepare_job(out: str, settings: dict, entries: list, *, restart: bool = False) -> dict:
    """Create or reopen the job folder ``out`` (process 0 only); returns the job document
    (``key``: the settings' hash, ``run``: this run's token).

    Raises:
        ValueError: ``out`` is a file, a non-empty folder that is no job, or a job with
            other settings (unless ``restart``, which discards its results).
    """
    key = settings_key(settings)
    path = os.path.join(out, MARKER)
    if os.path.exists(out) and not os.path.isdir(out):
        raise ValueError(f"--out {out!r} exists and is not a directory")
    os.makedirs(out, exist_ok=True)
    _sweep(out)
    if restart:
        _clear(out)
    elif os.path.isfile(path):
        old = read_json(path)
        if not isinstance(old, dict) or old.get("format") != FORMAT:
            raise ValueError(f"{path!r} is not a jaxrisk batch job ({FORMAT}) file")
        if old.get("key") != key:
            raise ValueError(
                f"--out {out!r} holds a job with other settings "
                f"({_differences(old.get('settings', {}), settings)}); give --restart to "
                "discard its results, or another --out"
            )
    elif foreign(out):
        raise ValueError(
            f"--out {out!r} is a non-empty directory that is not a jaxrisk batch job (no "
            f"{MARKER}); give a new or empty directory"
        )
    listed = _listed(entries)
    doc = dict(
        format=FORMAT,
        key=key,
        run=uuid.uuid4().hex,  # this run: what every process's report must carry
        manifest=_digest(listed),
        settings=settings,
        updated=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        recordings=listed,
    )
    write_json(path, doc)
    return doc


def check_job(out: str, key: str, entries: list) -> dict:
    """The job document, checked against this process's settings and manifest (processes
    other than 0, after process 0 prepared it).

    Raises:
        ValueError: another key or manifest: the processes were given different arguments.
    """
    path = os.path.join(out, MARKER)
    doc = read_json(path) if os.path.isfile(path) else {}
    if doc.get("key") != key:
        raise ValueError(
            f"{path!r} is for job {doc.get('key')!r} but this process computed {key!r}: "
            "every process must be given the same models, held objects and options"
        )
    if doc.get("manifest") != _digest(_listed(entries)):
        raise ValueError(
            f"{path!r} lists other recordings than this process's manifest: every process "
            "must read the same manifest"
        )
    return doc


def lock(out: str, index: int):
    """Hold ``.lock-<index>`` in ``out`` for this run (an open file; closing releases it).

    Raises:
        ValueError: another run of process ``index`` is still working in ``out``.
    """
    import fcntl

    if os.path.exists(out) and not os.path.isdir(out):
        raise ValueError(f"--out {out!r} exists and is not a directory")
    os.makedirs(out, exist_ok=True)
    f = open(os.path.join(out, f"{LOCK}{index}"), "w")  # noqa: SIM115
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        raise ValueError(
            f"--out {out!r}: another run of this job (process {index}) is still working in it"
        ) from None
    return f


def job_run(out: str) -> str | None:
    """The run token in ``out``'s job document, if it can be read."""
    try:
        doc = read_json(os.path.join(out, MARKER))
    except (OSError, ValueError):
        return None
    return doc.get("run") if isinstance(doc, dict) else None


def report(out: str, stats: dict) -> None:
    """Write this process's report ``processes/<i>.json`` (``stats`` carries ``process``)."""
    write_json(os.path.join(out, "processes", f"{stats['process']}.json"), stats)


def error_report(out: str, index: int, count: int, run: str, err: BaseException) -> None:
    """Report that process ``index`` stopped with ``err`` (so that the others stop waiting)."""
    report(
        out,
        dict(
            process=index,
            count=count,
            run=run,
            scored=[],
            skipped=[],
            failed=[],
            frames=0,
            seconds={},
            wall=0.0,
            error=" ".join(str(err).split()) or type(err).__name__,
        ),
    )


def wait_for_processes(out: str, count: int, run: str, poll: float = 1.0) -> list[dict]:
    """Wait until all ``count`` processes have reported this ``run`` in ``processes/``
    (done, or stopped with an error); returns the reports. A process that is lost ends
    this one through JAX's coordination service."""
    reports: dict[int, dict] = {}
    while len(reports) < count:
        for i in range(count):
            try:
                doc = read_json(os.path.join(out, "processes", f"{i}.json"))
            except (OSError, ValueError):
                continue
            if isinstance(doc, dict) and doc.get("run") == run:
                reports[i] = doc
        if len(reports) < count:
            time.sleep(poll)
    return [reports[i] for i in range(count)]


def recording_dir(out: str, name: str) -> str:
    return os.path.join(out, "recordings", name)


def failure_path(out: str, name: str) -> str:
    return os.path.join(out, "failed", name + ".json")


def read_record(out: str, name: str) -> dict | None:
    """The ``record.json`` of recording ``name``, or None (absent or unreadable)."""
    try:
        doc = read_json(os.path.join(recording_dir(out, name), "record.json"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def unfinished(out: str, entry, key: str) -> str | None:
    """None if ``entry`` is done in job ``key`` (module docstring), else why it is not."""
    record = read_record(out, entry.name)
    if record is None:
        return "not scored yet"
    if record.get("key") != key:
        return "scored with other settings"
    if record.get("path") != entry.path or record.get("options") != entry.options:
        return "its manifest line changed"
    if not same_inputs(record.get("fingerprint", {}), entry.inputs):
        return "its input changed"
    damage = intact(recording_dir(out, entry.name), record.get("outputs", {}))
    return None if damage is None else damage


def write_failure(out: str, entry, stage: str, err: BaseException, process: int) -> dict:
    """Record why ``entry`` failed (one line) in ``failed/<name>.json``."""
    doc = failure_document(entry, stage, err, process)
    write_json(failure_path(out, entry.name), doc)
    return doc


def failure_document(entry, stage: str, err: BaseException, process: int) -> dict:
    """Why ``entry`` failed, as ``failed/<name>.json`` and the summary hold it."""
    return dict(
        name=entry.name,
        path=entry.path,
        stage=stage,
        error=" ".join(str(err).split()) or type(err).__name__,
        type=type(err).__name__,
        process=process,
        time=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    )


def clear_failure(out: str, name: str) -> None:
    path = failure_path(out, name)
    if os.path.exists(path):
        os.unlink(path)
