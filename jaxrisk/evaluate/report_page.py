"""``report.html`` of an evaluation: one self-contained page of ``jaxrisk evaluate``'s output.

Built from the output folder alone (``summary.json``, ``dtw.png``, ``curve.png``,
``scenes/``): the methods ranked per protocol, the same-data curve, each value scene's
risk curves against the raters', the scenes' top views, failures, the settings and the
time taken.
"""

import glob
import os

import numpy as np

from jaxrisk.evaluate.outputs import CLOSED_LOOP_HEAD, closed_loop_rows
from jaxrisk.readers.tables import read_json
from jaxrisk.writers import html as h
from jaxrisk.writers.atomic import write_atomic
from jaxrisk.writers.html import number_cell as cell

REPORT = "report.html"
SCENES = 12  # value scenes charted, trajectory scenes shown


def _value_section(v: dict) -> str:
    rows = [
        [name, cell(s["least_hits"]), cell(s["most_hits"]), cell(s["scenes"]),
         cell(s["spearman"]), cell(s["kendall"])]
        for name, s in sorted(v["methods"].items(), key=lambda kv: -kv[1]["spearman"])
    ]  # fmt: skip
    head = ["model (by Spearman ρ)", "least-risky hits", "most-risky hits", "scenes",
            "Spearman ρ", "Kendall τ"]  # fmt: skip
    charts = []
    for s in v["scenes"][:SCENES]:
        order = np.argsort(np.asarray(s["raters"], float), kind="stable")
        xs = list(range(len(order)))
        series = [("raters", xs, [s["raters"][i] for i in order])]
        series += [(m, xs, [s["methods"][m]["risk"][i] for i in order]) for m in s["methods"]]
        title = f"scene {s['scene']}, held {s['held']}"
        charts.append(h.curves_svg(series, title=title, x_label="candidate (by raters' risk)"))
    return h.fragment(
        [
            h.table(head, rows),
            h.element("h3", "risk per candidate stream, safest by the raters first"),
            h.element("div", charts, class_="grid"),
        ]
    )


def _trajectory_rows(methods: dict, total_key: str) -> list:
    return [
        [name, cell(s["dtw_median_cm"], ".1f"), cell(s["dtw_mean_best95_cm"], ".1f"),
         cell(s.get("dtw_step_mean_cm"), ".1f"),
         cell(s.get("hazard_cost_mean")), cell(s["length_mean_m"]),
         cell(s["reached"]), cell(s[total_key]), cell(s["failed"])]
        for name, s in sorted(methods.items(), key=lambda kv: kv[1]["dtw_median_cm"])
    ]  # fmt: skip


HEAD = ["method (by DTW)", "DTW median (cm)", "DTW mean, best 95 % (cm)",
        "DTW per step, mean (cm)", "hazard cost", "length (m)", "reached", "of",
        "failed"]  # fmt: skip
KIND_HEAD = ["scenes", "method", "n", "DTW median (cm)", "DTW per step (cm)", "hazard cost"]


def _kind_rows(kinds: dict) -> list:
    return [
        [kind, name, cell(s["scenes"]), cell(s["dtw_median_cm"], ".1f"),
         cell(s["dtw_step_mean_cm"], ".1f"), cell(s["hazard_cost_mean"])]
        for kind, methods in kinds.items()
        for name, s in methods.items()
    ]  # fmt: skip


def _scene_pictures(folder: str) -> str:
    paths = sorted(glob.glob(os.path.join(glob.escape(folder), "scenes", "scene_*.png")))
    figures = [
        h.element(
            "figure",
            h.png_image(p, os.path.basename(p), 280),
            h.element("figcaption", os.path.basename(p)),
        )
        for p in paths[:SCENES]
    ]
    return h.element("div", figures, class_="grid") if figures else h.fragment([])


def _trajectory_tables(t: dict) -> list:
    """A trajectory result's methods table and its table per kind of scene."""
    return [
        h.table(HEAD, _trajectory_rows(t["methods"], "scenes")),
        h.element("h3", "by kind of scene (central objects passed)"),
        h.table(KIND_HEAD, _kind_rows(t.get("kinds", {}))),
    ]


def evaluation_report(folder: str, shown: str | None = None) -> str:
    """The report of the evaluation output ``folder`` as an HTML document (``shown``: the
    folder's name on the page, when it is being built under a temporary name)."""
    summary = read_json(os.path.join(folder, "summary.json"))
    v, t, r = summary.get("value"), summary.get("trajectory"), summary.get("recorded")
    about = (
        f"bundle {summary['bundle']}; world seed {summary['world_seed']}, evaluation seed "
        f"{summary['seed']}; {summary['seconds']:.0f} s"
    )
    sections = [("Summary", h.element("p", about, id="counts"))]
    if v:
        sections.append(("Value protocol", _value_section(v)))
    if t:
        dtw = os.path.join(folder, "dtw.png")
        box = h.png_image(dtw, "DTW per method", 640) if os.path.isfile(dtw) else None
        sections.append(
            (
                "Trajectory protocol",
                h.fragment([*_trajectory_tables(t), box, _scene_pictures(folder)]),
            )
        )
    u = summary.get("trajectory_unseen")
    if u:
        sections.append(("Unseen objects", h.table(HEAD, _trajectory_rows(u["methods"], "scenes"))))
    c = summary.get("trajectory_cluttered")
    if c:
        sections.append(("Cluttered scenes", h.fragment(_trajectory_tables(c))))
    closed = summary.get("closed_loop")
    if closed:
        sections.append(("Closed loop", h.table(list(CLOSED_LOOP_HEAD), closed_loop_rows(closed))))
    curve = summary.get("curve")
    if curve:
        picture = os.path.join(folder, "curve.png")
        rows = [
            [cell(p["demonstrations"]), name, method, cell(s["dtw_median_cm"], ".1f"),
             cell(s["dtw_step_mean_cm"], ".1f"), cell(s["hazard_cost_mean"])]
            for p in curve["points"]
            for name in curve["config"]["scene_sets"]
            for method, s in p[name]["methods"].items()
        ]  # fmt: skip
        head = ["N", "scenes", "method", "DTW median (cm)", "DTW per step (cm)", "hazard cost"]
        sections.append(
            (
                "Same-data curve",
                h.fragment(
                    [
                        h.png_image(picture, "same-data curve", 900)
                        if os.path.isfile(picture)
                        else None,
                        h.table(head, rows),
                    ]
                ),
            )
        )
    if r:
        cases = [
            [c.get("recording", "?"), c["held"], f"{c['frames'][0]}–{c['frames'][1]}"]
            + [cell(c["methods"][m].get("dtw_cm"), ".1f") for m in r["methods"]]
            for c in r["cases"]
        ]
        sections.append(
            (
                "Your recordings",
                h.fragment(
                    [
                        h.table(HEAD, _trajectory_rows(r["methods"], "cases")),
                        h.element("h3", "every carry: DTW to the recorded path (cm)"),
                        h.table(["recording", "held", "frames", *r["methods"]], cases),
                    ]
                ),
            )
        )
    failed = []
    for name, part in (("trajectory", t), ("recorded", r)):
        for method, s in (part or {}).get("methods", {}).items():
            if s.get("failed"):
                failed.append([name, method, cell(s["failed"])])
    sections.append(
        (
            "Failures",
            h.table(["protocol", "method", "failed"], failed) if failed else h.element("p", "none"),
        )
    )
    settings = {
        k: part["config"]
        for k, part in (("value", v), ("trajectory", t), ("closed_loop", closed), ("recorded", r))
        if part
    }
    sections.append(("Settings", h.pretty_json(settings)))
    sections.append(("Timings", h.element("p", f"{summary['seconds']:.1f} s in all")))
    return h.page("jaxrisk evaluate", os.path.abspath(shown or folder), sections)


def write_evaluation_report(folder: str, shown: str | None = None) -> str:
    """Write ``report.html`` in ``folder`` (atomically); returns its path."""
    path = os.path.join(folder, REPORT)
    write_atomic(path, evaluation_report(folder, shown))
    return path
