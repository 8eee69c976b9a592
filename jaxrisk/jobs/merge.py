"""The merged table of a dataset job, written once (by process 0) when every share is done.

``merged/`` (built under a temporary name and swapped in whole):

========================  ==============================================================
``values.csv``            every frame of every finished recording, in manifest order
``trajectories.csv``      recording, held, risk, valid, frames: one row per pair
``ranking.json``          per held object, the finished recordings from safest to riskiest
``summary.json``          counts, failures with their errors, recordings not scored,
                          per-process timings and throughput (written last)
========================  ==============================================================
"""

import csv
import hashlib
import io
import os

from jaxrisk.jobs import folder as records
from jaxrisk.readers.tables import read_json
from jaxrisk.writers.atomic import atomic_directory, write_atomic, write_json


def _finished(out: str, entry, key: str):
    """(record, values.csv bytes) of a finished recording, else None."""
    record = records.read_record(out, entry.name)
    if record is None or record.get("key") != key or record.get("path") != entry.path:
        return None
    path = os.path.join(records.recording_dir(out, entry.name), "values.csv")
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError:
        return None
    if hashlib.sha256(data).hexdigest() != record.get("outputs", {}).get("values.csv"):
        return None
    return record, data


def _process_stats(out: str, count: int) -> list[dict]:
    stats = []
    for i in range(count):
        path = os.path.join(out, "processes", f"{i}.json")
        try:
            doc = read_json(path)
        except (OSError, ValueError):
            continue
        if doc.get("count") != count:
            continue
        wall = max(doc.get("wall", 0.0), 1e-9)
        stats.append(
            dict(
                process=i,
                scored=len(doc["scored"]),
                skipped=len(doc["skipped"]),
                failed=len(doc["failed"]),
                frames=doc["frames"],
                wall_s=round(wall, 3),
                frames_per_s=round(doc["frames"] / wall, 2),
                seconds={k: round(v, 3) for k, v in doc["seconds"].items()},
                **({"error": doc["error"]} if doc.get("error") else {}),
            )
        )
    return stats


def _reported_failures(out: str, count: int) -> dict[str, dict]:
    """Failures the processes' reports of this run hold, by recording name."""
    found: dict[str, dict] = {}
    for i in range(count):
        try:
            doc = read_json(os.path.join(out, "processes", f"{i}.json"))
        except (OSError, ValueError):
            continue
        for failure in doc.get("failed", []) if doc.get("count") == count else []:
            if isinstance(failure, dict) and isinstance(failure.get("name"), str):
                found[failure["name"]] = failure
    return found


def merge_job(out: str, entries: list, key: str, process_count: int = 1) -> dict:
    """Write ``merged/`` for ``entries`` (module docstring); returns the summary."""
    finished, failed, missing = [], [], []
    reported = _reported_failures(out, process_count)
    for entry in entries:
        got = _finished(out, entry, key)
        if got is not None:
            finished.append((entry, *got))
            continue
        path = records.failure_path(out, entry.name)
        try:
            failed.append(read_json(path))
        except (OSError, ValueError):
            if entry.name in reported:  # its own record could not be written: the report's
                failed.append(reported[entry.name])
            else:
                missing.append(dict(name=entry.name, path=entry.path))
    held = [t["held"] for t in finished[0][1]["trajectory"]] if finished else []
    summary = dict(
        key=key,
        recordings=len(entries),
        finished=len(finished),
        failed=failed,
        missing=missing,
        frames=sum(r["frames"] for _, r, _ in finished),
        held=held,
        processes=_process_stats(out, process_count),
    )
    with atomic_directory(
        os.path.join(out, "merged"), marker="summary.json", what="merged table"
    ) as tmp:
        with open(os.path.join(tmp, "values.csv"), "wb") as f:
            f.write(b"recording,frame,time_s,held,risk,valid\n")
            for _, _, data in finished:
                f.write(data.split(b"\n", 1)[1] if b"\n" in data else b"")
        write_atomic(os.path.join(tmp, "trajectories.csv"), _trajectories(finished))
        write_json(os.path.join(tmp, "ranking.json"), _ranked(finished, held))
        write_json(os.path.join(tmp, "summary.json"), summary)
    return summary


def _trajectories(finished) -> str:
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(["recording", "held", "risk", "valid", "frames"])
    for entry, record, _ in finished:
        for t in record["trajectory"]:
            writer.writerow(
                [entry.name, t["held"], f"{t['risk']:.6f}", int(t["valid"]), record["frames"]]
            )
    return text.getvalue()


def _ranked(finished, held: list[str]) -> dict:
    """Per held object: finished recordings by ascending risk, ties in manifest order."""
    doc = {}
    for k, name in enumerate(held):
        rows = [(r["trajectory"][k]["risk"], i) for i, (_, r, _) in enumerate(finished)]
        doc[name] = [
            dict(
                recording=finished[i][0].name,
                risk=risk,
                valid=finished[i][1]["trajectory"][k]["valid"],
                frames=finished[i][1]["frames"],
            )
            for risk, i in sorted(rows)
        ]
    return doc


def summary_line(summary: dict) -> str:
    """One line: how many recordings finished, failed, are missing."""
    return (
        f"{summary['finished']}/{summary['recordings']} recordings finished "
        f"({summary['frames']} frames), {len(summary['failed'])} failed, "
        f"{len(summary['missing'])} not scored"
    )
