"""``report.html`` of a dataset job: one self-contained page a person opens to see it.

Built from the job folder alone (``job.json``, ``merged/``, ``recordings/<name>/``): the
counts, the ranking per held object, value curves per recording and held object, the
riskiest frames with their risk pictures (where the job wrote ``--pictures``), the
failures and recordings not scored, the settings and the per-process timings.
"""

import csv
import glob
import os

import numpy as np

from jaxrisk.jobs import folder as records
from jaxrisk.readers.tables import read_json
from jaxrisk.writers import html as h
from jaxrisk.writers.atomic import write_atomic
from jaxrisk.writers.html import number_cell as cell
from jaxrisk.writers.names import file_name, unique_names

REPORT = "report.html"
CURVES = 120  # recordings with a value chart (the rest: in the tables)
RISKIEST = 6  # riskiest frames shown per held object


def _values(path: str) -> dict:
    """``merged/values.csv`` → ``{recording: {held: (frames, risks)}}`` (invalid: NaN)."""
    out: dict = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            frames, risks = out.setdefault(row["recording"], {}).setdefault(row["held"], ([], []))
            frames.append(int(row["frame"]))
            ok = row["valid"] == "1" and row["risk"] not in ("", "nan")
            risks.append(float(row["risk"]) if ok else np.nan)
    return out


def _pictures(out: str, name: str, key: str, frame: int) -> list[tuple[str, str]]:
    """The overlay and risk pictures of a frame, where the job wrote them (a recording's
    folder holds one recording's ``frames/<its file name>/<held key>/``)."""
    found = []
    if "\x00" in name or "\x00" in key:
        return found  # not a name a job writes (it could not be a path)
    for kind in ("overlay", "risk"):
        pattern = os.path.join(
            glob.escape(records.recording_dir(out, name)), "frames", "*", glob.escape(key),
            f"{frame:06d}_{kind}.png",
        )  # fmt: skip
        found += [(kind, p) for p in sorted(glob.glob(pattern))[:1]]
    return found


def _ranking_section(ranking: dict) -> str:
    parts = []
    for held, rows in ranking.items():
        cells = [
            [cell(i + 1), r["recording"], cell(r["risk"]), "yes" if r["valid"] else "no",
             cell(r["frames"])]
            for i, r in enumerate(rows)
        ]  # fmt: skip
        parts.append(h.element("h3", f"held: {held} — safest first"))
        parts.append(h.table(["rank", "recording", "risk", "valid", "frames"], cells))
    return h.fragment(parts) if parts else h.element("p", "no recording finished", class_="note")


def _curves_section(values: dict) -> str:
    charts = []
    for name in list(values)[:CURVES]:
        series = [(held, frames, risks) for held, (frames, risks) in values[name].items()]
        charts.append(h.element("figure", h.curves_svg(series, title=name), class_="chart"))
    more = len(values) - CURVES
    note = f"… and {more} more recordings (in the tables)"
    return h.fragment(
        [
            h.element("div", charts, class_="grid") if charts else None,
            h.element("p", note, class_="note") if more > 0 else None,
        ]
    )


def _riskiest_section(out: str, values: dict, held_names: list[str]) -> str:
    parts, pictures_seen = [], False
    keys = unique_names([file_name(x) for x in held_names])  # as the pictures are named
    for held, key in zip(held_names, keys, strict=True):
        frames = [
            (risk, name, frame)
            for name, by_held in values.items()
            for frame, risk in zip(*by_held.get(held, ([], [])), strict=True)
            if np.isfinite(risk)
        ]
        frames.sort(key=lambda x: -x[0])
        figures = []
        for risk, name, frame in frames[:RISKIEST]:
            found = _pictures(out, name, key, frame)
            pictures_seen |= bool(found)
            images = [h.png_image(p, f"{name} frame {frame} {kind}") for kind, p in found]
            caption = f"{name}, frame {frame}: risk {risk:.3f}"
            figures.append(
                h.element("figure", images, h.element("figcaption", caption), class_="riskiest")
            )
        parts.append(h.element("h3", f"held: {held}"))
        parts.append(h.element("div", figures, class_="grid"))
    if not pictures_seen:
        note = (
            "no pictures in this job: run it with --pictures to see the riskiest frames' "
            "risk images here"
        )
        parts.append(h.element("p", note, class_="note"))
    return h.fragment(parts)


def _failures_section(summary: dict) -> str:
    rows = [
        [f.get("name", "?"), f.get("stage", "?"), f.get("error", "")] for f in summary["failed"]
    ]
    missing = [[m["name"], m.get("path", "")] for m in summary["missing"]]
    parts = []
    if rows:
        parts.append(h.table(["recording", "stage", "error"], rows, cls="bad"))
    if missing:
        parts.append(h.element("h3", "not scored (rerun the job to score them)"))
        parts.append(h.table(["recording", "path"], missing))
    return h.fragment(parts) if parts else h.element("p", "none")


def _timings_section(summary: dict) -> str:
    rows = []
    for p in summary.get("processes", []):
        s = p.get("seconds", {})
        rows.append(
            [cell(p["process"]), cell(p["scored"]), cell(p["skipped"]),
             cell(p["failed"]), cell(p["frames"]), cell(p["wall_s"], ".1f"),
             cell(p["frames_per_s"], ".2f"), cell(s.get("first_call"), ".2f"),
             cell(s.get("score"), ".2f"), cell(s.get("open"), ".2f"),
             cell(s.get("write"), ".2f")]
        )  # fmt: skip
    head = ["process", "scored", "skipped", "failed", "frames", "wall (s)", "frames/s",
            "first call (s)", "score (s)", "open (s)", "write (s)"]  # fmt: skip
    return h.table(head, rows) if rows else h.element("p", "no process report", class_="note")


def job_report(out: str) -> str:
    """The report of the job folder ``out`` as an HTML document (module docstring)."""
    summary = read_json(os.path.join(out, "merged", "summary.json"))
    ranking = read_json(os.path.join(out, "merged", "ranking.json"))
    values = _values(os.path.join(out, "merged", "values.csv"))
    job = read_json(os.path.join(out, records.MARKER))
    held = list(summary.get("held") or ranking)
    counts = (
        f"{summary['finished']} of {summary['recordings']} recordings finished "
        f"({summary['frames']} frames), {len(summary['failed'])} failed, "
        f"{len(summary['missing'])} not scored; held objects: {', '.join(held) or 'none'}"
    )
    sections = [
        ("Summary", h.element("p", counts, id="counts")),
        ("Ranking", _ranking_section(ranking)),
        ("Value curves", _curves_section(values)),
        ("Riskiest frames", _riskiest_section(out, values, held)),
        ("Failures", _failures_section(summary)),
        ("Settings", h.pretty_json(job.get("settings", job))),
        ("Timings", _timings_section(summary)),
    ]
    return h.page("jaxrisk batch", os.path.abspath(out), sections)


def write_job_report(out: str) -> str:
    """Write ``report.html`` in the job folder ``out`` (atomically); returns its path."""
    path = os.path.join(out, REPORT)
    write_atomic(path, job_report(out))
    return path
