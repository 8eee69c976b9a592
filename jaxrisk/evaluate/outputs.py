"""The evaluation's outputs: ``report.md`` tables in the paper's form, CSVs and pictures."""

import csv
import io

import cv2
import numpy as np

from jaxrisk.writers.pictures import hue

COLUMNS_VALUE = ("least-risky hits", "most-risky hits", "Spearman ρ", "Kendall τ")


def _markdown(head: tuple[str, ...], rows: list[str]) -> str:
    """A markdown table: the header, its rule and ``rows`` (each ``| … |``)."""
    return "\n".join(["| " + " | ".join(head) + " |", "|---" * len(head) + "|", *rows])


def _ci(s: dict, key: str, fmt: str) -> str:
    """`` [lo, hi]`` of a summary's 95 % interval (empty without one)."""
    lo_hi = s.get(f"{key}_95")
    return "" if lo_hi is None else f" [{format(lo_hi[0], fmt)}, {format(lo_hi[1], fmt)}]"


def value_table(value: dict) -> str:
    """Table 1's form: one row per model / ablation, with paired bootstrap 95 % intervals
    and the difference of ρ to the oracle row."""
    rows = [
        f"| {name} | {s['least_hits']}/{s['scenes']} ({s['least_rate']:.0f} %"
        f"{_ci(s, 'least_rate', '.0f')}) | "
        f"{s['most_hits']}/{s['scenes']} ({s['most_rate']:.0f} %{_ci(s, 'most_rate', '.0f')}) | "
        f"{s['spearman']:.3f}{_ci(s, 'spearman', '.3f')} | {s['kendall']:.3f} | "
        f"{_ci(s, 'spearman_minus_oracle', '+.3f').strip() or '—'} |"
        for name, s in value["methods"].items()
    ]
    return _markdown(("model", *COLUMNS_VALUE, "ρ − oracle, 95 %"), rows)


def _cell(x, fmt: str) -> str:
    return "—" if x is None else format(x, fmt)


def trajectory_table(trajectory: dict, methods: dict | None = None) -> str:
    """Table 2's form: DTW to the demonstration (the paper's form and the mean per-step
    deviation) and the raters' judgement, per method, with paired bootstrap 95 % intervals
    and the difference of median DTW to MPPI (``methods``: one kind of scene's summaries)."""
    head = (
        "method",
        "DTW median (cm)",
        "DTW mean, best 95 % (cm)",
        "DTW per step, mean (cm)",
        "hazard cost (mean)",
        "DTW median − MPPI, 95 %",
        "min clearance to hazardous, median (m)",
        "collisions",
        "length (m)",
        "reached",
        "failed",
    )
    rows = [
        f"| {name} | {s['dtw_median_cm']:.1f}{_ci(s, 'dtw_median_cm', '.1f')} | "
        f"{s['dtw_mean_best95_cm']:.1f} | "
        f"{s['dtw_step_mean_cm']:.1f}{_ci(s, 'dtw_step_mean_cm', '.1f')} | "
        f"{s['hazard_cost_mean']:.3f}{_ci(s, 'hazard_cost_mean', '.3f')} | "
        f"{_ci(s, 'dtw_median_cm_minus_mppi', '+.1f').strip() or '—'} | "
        f"{_cell(s['min_clearance_hazardous_median_m'], '+.3f')}"
        f" | {s['collisions']} | {s['length_mean_m']:.3f} | {s['reached']}/{s['scenes']} | "
        f"{s['failed']} |"
        for name, s in (methods or trajectory["methods"]).items()
    ]
    return _markdown(head, rows)


def kinds_table(trajectory: dict) -> str:
    """Per kind of scene (no, one, several central objects): each method's median DTW,
    mean per-step DTW and hazard cost."""
    rows = [
        f"| {kind} | {name} | {s['scenes']} | {s['dtw_median_cm']:.1f} | "
        f"{s['dtw_step_mean_cm']:.1f} | {s['hazard_cost_mean']:.3f} |"
        for kind, methods in trajectory.get("kinds", {}).items()
        for name, s in methods.items()
    ]
    head = ("scenes", "method", "n", "DTW median (cm)", "DTW per step (cm)", "hazard cost")
    return _markdown(head, rows)


CLOSED_LOOP_HEAD = (
    "scenes",
    "method",
    "reached",
    "hazard cost (mean)",
    "− static map, 95 %",
    "DTW median (cm)",
    "DTW − static map, 95 %",
    "collisions with the moving object",
    "closest to it, median (m)",
    "replans/s",
)


def closed_loop_rows(closed: dict) -> list[list[str]]:
    """The closed-loop table's cells: per kind of scene and method."""
    rows = []
    for kind, methods in closed["kinds"].items():
        for name, s in methods.items():
            lo, hi = s["hazard_cost_mean_95"]
            d_lo, d_hi = s["hazard_cost_minus_static_map_95"]
            dtw = s.get("dtw_median_cm")
            dtw_ci = s.get("dtw_median_minus_static_map_95")
            dtw_diff = "—" if dtw_ci is None else f"[{dtw_ci[0]:+.1f}, {dtw_ci[1]:+.1f}]"
            hits = s.get("mover_collisions")
            rows.append([
                kind, name, f"{s['reached']}/{s['scenes']}",
                f"{s['hazard_cost_mean']:.3f} [{lo:.3f}, {hi:.3f}]",
                f"[{d_lo:+.3f}, {d_hi:+.3f}]", _cell(dtw, ".1f"), dtw_diff,
                "—" if hits is None else f"{hits}/{s['scenes']}",
                _cell(s.get("mover_closest_median_m"), ".3f"),
                _cell(s.get("replans_per_s_median"), ".2f"),
            ])  # fmt: skip
    return rows


def closed_loop_table(closed: dict) -> str:
    """The closed-loop protocol per kind of scene (static, moving) and method."""
    rows = ["| " + " | ".join(r) + " |" for r in closed_loop_rows(closed)]
    return _markdown(CLOSED_LOOP_HEAD, rows)


def closed_loop_csv(closed: dict) -> str:
    """One row per scene, kind and method: the closed loop's metrics."""
    keys = ("reached", "goal_miss", "hazard_cost", "collisions", "time_steps", "dtw_cm",
            "mover_hazard_cost", "mover_closest_m", "mover_collision", "replans_per_s")  # fmt: skip
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["scene", "kind", "held", "moving object", "method", *keys])
    for s in closed["scenes"]:
        mover = s["mover"]["category"] if s["mover"] else ""
        for method, m in s["methods"].items():
            cells = ["" if m.get(k) is None else m[k] for k in keys]
            w.writerow([s["scene"], s["kind"], s["held"], mover, method, *cells])
    return buf.getvalue()


def curve_table(curve: dict) -> str:
    """The same-data curve: per N and scene set, each method's median DTW (95 %), mean
    per-step DTW and mean hazard cost (95 %)."""
    from jaxrisk.evaluate.curve import curve_rows

    rows = [
        f"| {r['demonstrations']} | {r['scenes']} | {r['method']} | "
        f"{r['dtw_median_cm']:.1f}{_ci(r, 'dtw_median_cm', '.1f')} | "
        f"{r['dtw_step_mean_cm']:.1f} | "
        f"{r['hazard_cost_mean']:.3f}{_ci(r, 'hazard_cost_mean', '.3f')} |"
        for r in curve_rows(curve)
    ]
    head = ("N", "scenes", "method", "DTW median (cm)", "DTW per step (cm)", "hazard cost")
    return _markdown(head, rows)


def demonstration_curve_csv(curve: dict) -> str:
    """``curve.csv``: one row per (N, scene set, method)."""
    from jaxrisk.evaluate.curve import curve_rows

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["demonstrations", "scenes", "method", "dtw_median_cm", "dtw_median_low",
                "dtw_median_high", "dtw_step_mean_cm", "hazard_cost_mean", "hazard_cost_low",
                "hazard_cost_high"])  # fmt: skip
    for r in curve_rows(curve):
        d95 = r["dtw_median_cm_95"] or [None, None]
        h95 = r["hazard_cost_mean_95"] or [None, None]
        w.writerow([r["demonstrations"], r["scenes"], r["method"], f"{r['dtw_median_cm']:.3f}",
                    *(_cell(x, ".3f") for x in d95), f"{r['dtw_step_mean_cm']:.3f}",
                    f"{r['hazard_cost_mean']:.5f}", *(_cell(x, ".5f") for x in h95)])  # fmt: skip
    return buf.getvalue()


def curve_picture(curve: dict, size=(380, 1000)) -> np.ndarray:
    """``curve.png``: median DTW (left) and mean hazard cost (right) against the number of
    demonstrations (log scale), one line per method (thin with squares: unseen objects;
    cluttered scenes are in the table only); the demonstration itself is the DTW 0 line."""
    from jaxrisk.evaluate.curve import curve_rows

    rows = curve_rows(curve)
    h, w = size
    img = np.full((h, w, 3), 255, np.uint8)
    counts = sorted({r["demonstrations"] for r in rows})
    methods = list(dict.fromkeys(r["method"] for r in rows))
    lx = np.log10(counts)
    span = max(float(lx[-1] - lx[0]), 1e-6)
    legend = 150
    panel = (w - legend) // 2
    for k, (key, title) in enumerate(
        (("dtw_median_cm", "DTW median (cm)"), ("hazard_cost_mean", "hazard cost (mean)"))
    ):
        x0, x1, y0, y1 = k * panel + 55, (k + 1) * panel - 15, h - 45, 35
        top = max(r[key] for r in rows) * 1.1 or 1.0
        xs = lambda n, a=x0, b=x1: int(a + (b - a) * (np.log10(n) - lx[0]) / span)  # noqa: E731
        ys = lambda v, a=y0, b=y1, t=top: int(a - (a - b) * v / t)  # noqa: E731
        cv2.rectangle(img, (x0, y1), (x1, y0), (0, 0, 0), 1)
        _caption(img, f"{title} against demonstrations", (x0, 22), 0.45)
        for tick in np.linspace(0, top, 5):
            cv2.line(img, (x0 - 4, ys(tick)), (x0, ys(tick)), (0, 0, 0), 1)
            _caption(
                img, f"{tick:.2f}" if top < 1 else f"{tick:.0f}", (x0 - 48, ys(tick) + 4), 0.35
            )
        for n in counts:
            cv2.line(img, (xs(n), y0), (xs(n), y0 + 4), (0, 0, 0), 1)
            _caption(img, str(n), (xs(n) - 10, y0 + 18), 0.35)
        _caption(img, "demonstrations (N)", ((x0 + x1) // 2 - 50, h - 8), 0.4)
        for i, method in enumerate(methods):
            colour = (0, 0, 0) if method == "demonstration" else hue(i)
            for name in curve["config"]["scene_sets"]:
                if name == "cluttered":
                    continue
                pts = [(xs(r["demonstrations"]), ys(r[key])) for r in rows
                       if r["method"] == method and r["scenes"] == name]  # fmt: skip
                thin = name == "unseen"
                cv2.polylines(img, [np.array(pts, np.int32)], False, colour, 1 if thin else 2)
                for p in pts:
                    if thin:
                        cv2.rectangle(img, (p[0] - 3, p[1] - 3), (p[0] + 3, p[1] + 3), colour, 1)
                    else:
                        cv2.circle(img, p, 3, colour, -1)
    for i, method in enumerate(methods):
        colour = (0, 0, 0) if method == "demonstration" else hue(i)
        y = 45 + 18 * i
        cv2.line(img, (w - legend + 5, y), (w - legend + 25, y), colour, 2)
        _caption(img, method, (w - legend + 30, y + 4), 0.38)
    if "unseen" in curve["config"]["scene_sets"]:
        _caption(img, "thin, squares: unseen", (w - legend + 5, 45 + 18 * len(methods) + 10), 0.35)
    return img


def recorded_table(recorded: dict) -> str:
    """Your recordings: DTW to your demonstrations and the map's judgement, per method."""
    head = (
        "method",
        "DTW median (cm)",
        "DTW mean, best 95 % (cm)",
        "closest clearance to the α-balls, median (m)",
        "inside a ball",
        "length (m)",
        "reached",
        "failed",
    )
    rows = [
        f"| {name} | {s['dtw_median_cm']:.1f} | {s['dtw_mean_best95_cm']:.1f} | "
        f"{_cell(s['map_clearance_median_m'], '+.3f')} | {s['inside_balls']} | "
        f"{s['length_mean_m']:.3f} | {s['reached']}/{s['cases']} | {s['failed']} |"
        for name, s in recorded["methods"].items()
    ]
    return _markdown(head, rows)


def report_markdown(summary: dict) -> str:
    """The whole ``report.md``."""
    v, t, r = summary.get("value"), summary.get("trajectory"), summary.get("recorded")
    parts = [
        "# jaxrisk evaluate",
        "",
        f"Bundle: `{summary['bundle']}`; world seed {summary['world_seed']}, evaluation seed "
        f"{summary['seed']}; {summary['seconds']:.0f} s."
        + (
            " Held-out scenes of the synthetic world: the demonstrator's own hazard model "
            "is the raters."
            if v or t
            else ""
        ),
    ]
    if v:
        c = v["config"]
        parts += [
            "",
            "## Value protocol (the paper's Table 1)",
            "",
            f"{c['scenes']} scenes × 5 candidate streams, each stopping "
            f"{100 * c['gaps'][0]:g}–{100 * c['gaps'][1]:g} cm short of its object; first and "
            f"last {c['first_last']} of {c['frames']} frames, "
            f"P{100 * c['quantile']:.0f} frame value, mean; raters: "
            "the demonstrator's own risk of each approach (its hazard of the object "
            "approached, times P(it would not come as close)); 95 % intervals: paired "
            "bootstrap over the scenes. The oracle row is the same posterior with the "
            "demonstrator's own likelihood and table: what a perfectly trained bundle would "
            "score.",
            "",
            value_table(v),
        ]
    if t:
        c = t["config"]
        parts += [
            "",
            "## Trajectory protocol (the paper's Table 2)",
            "",
            f"{c['scenes']} scenes; α = {c['alpha']}; DTW in the top view, each path "
            f"resampled to {c['dtw_points']} points by arc length; uniform radius "
            f"{t['uniform_radius']['radius']:g} m"
            + (" (tuned on separate scenes)." if c["uniform_radius"] is None else ".")
            + " The learned policy sees the objects detected in the same camera's frame."
            " DTW per step: the mean deviation along the optimal warping (the paper's form"
            " grows with the warping's length). 95 % intervals: paired bootstrap over the"
            " scenes.",
            "",
            trajectory_table(t),
            "",
            "By kind of scene (the central objects the demonstration passed):",
            "",
            kinds_table(t),
        ]
    u = summary.get("trajectory_unseen")
    if u:
        parts += [
            "",
            "### Unseen objects",
            "",
            "Scenes whose passed hazardous object is of a category no training "
            "demonstration showed (the table above: scenes of seen categories only).",
            "",
            trajectory_table(u),
        ]
    c = summary.get("trajectory_cluttered")
    if c:
        parts += [
            "",
            "### Cluttered scenes",
            "",
            "Scenes of their own stream with one or two objects more beside the carry's line "
            "(the demonstration passes several central objects), every method as above.",
            "",
            trajectory_table(c),
            "",
            kinds_table(c),
        ]
    curve = summary.get("curve")
    if curve:
        unseen = curve["config"]["unseen"]
        parts += [
            "",
            "## Same-data curve",
            "",
            "Both learners — the bundle and the learned policy — trained on the world's "
            f"first N demonstrations for N = {', '.join(map(str, curve['config']['counts']))}"
            " (the same carries, the same 10 % held out for early stopping, budgets scaled by "
            "one rule); the trajectory tables above are the largest N's."
            + (
                f" {len(curve['config']['unseen_categories'])} categories (a seeded fifth of "
                "the movable ones) are in no training demonstration."
                if unseen
                else ""
            ),
            "",
            curve_table(curve),
            "",
            "![curve](curve.png)",
        ]
    closed = summary.get("closed_loop")
    if closed:
        c = closed["config"]
        parts += [
            "",
            "## Closed loop (imagined frames, scenes that move)",
            "",
            f"{c['scenes']} held-out trajectory scenes, each static and with an object "
            f"moving across the carry at {100 * c['mover_speed']:g} cm per step; every method "
            f"moves the held object at most {100 * c['step']:g} cm per step. imagined: MPPI "
            f"({c['samples']} candidates × {c['horizon']} imagined steps, "
            f"{c['iterations']} iterations per replan) in the loop; static map: MPPI on the "
            "first frame's risk map, planned once; straight: the straight line. Hazard cost: "
            "the raters' (the moving object's at the same instant). 95 % intervals: paired "
            "bootstrap over the scenes.",
            "",
            closed_loop_table(closed),
        ]
    if r:
        c = r["config"]
        parts += [
            "",
            "## Your recordings (the trajectory protocol)",
            "",
            f"{len(r['cases'])} carries in {len(c['recordings'])} recordings; α = "
            f"{c['alpha']}; DTW in 3-D against each recorded carry, both resampled to "
            f"{c['dtw_points']} points by arc length.",
            "",
            recorded_table(r),
        ]
    return "\n".join(parts) + "\n"


def stream_risks_csv(value: dict) -> str:
    """One row per (scene, candidate): raters and every method's stream risk."""
    methods = list(value["methods"])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["scene", "held", "candidate", "category", "hazard", "raters", *methods])
    for s in value["scenes"]:
        for k, cat in enumerate(s["categories"]):
            risks = [f"{s['methods'][m]['risk'][k]:.6f}" for m in methods]
            w.writerow(
                [
                    s["scene"],
                    s["held"],
                    k,
                    cat,
                    f"{s['hazard'][k]:.2f}",
                    f"{s['raters'][k]:.6f}",
                    *risks,
                ]
            )
    return buf.getvalue()


def trajectories_csv(cases: list[dict], key: str = "scene") -> str:
    """One row per path point: scene (or case), method, index, x, y, z (metres; the
    camera frame of the scene's observation)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([key, "method", "index", "x", "y", "z"])
    for i, s in enumerate(cases):
        for method, m in s["methods"].items():
            for j, p in enumerate(m["path"]):
                w.writerow([s.get("scene", i), method, j, *(f"{x:.5f}" for x in p)])
    return buf.getvalue()


def _caption(img, text, xy, scale=0.42):
    cv2.putText(img, text, xy, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 1, cv2.LINE_AA)


def dtw_boxplot(trajectory: dict, size=(360, 640)) -> np.ndarray:
    """Per method a box (quartiles), whiskers (min–max) and median of DTW (cm)."""
    methods = [m for m in trajectory["methods"] if m != "demonstration"]
    data = {m: [s["methods"][m]["dtw_cm"] for s in trajectory["scenes"]] for m in methods}
    h, w = size
    img = np.full((h, w, 3), 255, np.uint8)
    top = max(max(v) for v in data.values()) * 1.05 or 1.0
    y = lambda v: int(h - 40 - (h - 80) * v / top)  # noqa: E731
    _caption(img, "DTW to the demonstration (cm), per scene", (10, 20), 0.5)
    for tick in np.linspace(0, top, 5):
        cv2.line(img, (50, y(tick)), (w - 10, y(tick)), (225, 225, 225), 1)
        _caption(img, f"{tick:.0f}", (8, y(tick) + 4), 0.35)
    step = (w - 70) / len(methods)
    for i, m in enumerate(methods):
        x = int(60 + step * (i + 0.5))
        q0, q1, q2, q3, q4 = np.percentile(data[m], [0, 25, 50, 75, 100])
        colour = hue(i)
        cv2.line(img, (x, y(q0)), (x, y(q4)), colour, 1)
        cv2.rectangle(img, (x - 18, y(q3)), (x + 18, y(q1)), colour, 2)
        cv2.line(img, (x - 18, y(q2)), (x + 18, y(q2)), (0, 0, 0), 2)
        _caption(img, m, (x - 4 * len(m), h - 18), 0.38)
    return img


def top_view(scene: dict, half: np.ndarray, hazard: list[float], size: int = 420) -> np.ndarray:
    """One trajectory scene from above: objects (red: hazardous for the held object),
    the demonstration (black) and every method's path (coloured, legend)."""
    h = int(size * half[1] / half[0])
    img = np.full((h + 40, size, 3), 255, np.uint8)
    to_px = lambda p: (
        int((p[0] + half[0]) / (2 * half[0]) * size),  # noqa: E731
        int((p[1] + half[1]) / (2 * half[1]) * h) + 30,
    )
    for obj, hz in zip(scene["objects"], hazard, strict=True):
        c, s = np.array(obj["centre"]), np.array(obj["size"][:2])
        colour = (int(255 * hz), int(200 * (1 - hz)), 60)
        cv2.rectangle(img, to_px(c - s / 2), to_px(c + s / 2), colour, -1)
    for i, (method, m) in enumerate(scene["methods"].items()):
        colour = (0, 0, 0) if method == "demonstration" else hue(i - 1)
        pts = np.array([to_px(p) for p in m["path"]], np.int32)
        cv2.polylines(img, [pts], False, colour, 2 if method == "demonstration" else 1)
        _caption(img, method, (8 + 100 * (i % 4), 14 + 12 * (i // 4)), 0.35)
        cv2.line(
            img,
            (8 + 100 * (i % 4) - 6, 10 + 12 * (i // 4)),
            (8 + 100 * (i % 4) - 1, 10 + 12 * (i // 4)),
            colour,
            2,
        )
    return img
