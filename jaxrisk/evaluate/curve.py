"""Same-data curves: the trajectory protocol against the number of demonstrations.

For each N of a curve, every learner is trained on the world's first N carries
(:mod:`.learners`: the same carries, the same early stopping, budgets scaled by one rule)
and the trajectory protocol runs on the same held-out scenes with that bundle's map and
those policies. With ``unseen`` the carries showing a fifth of the categories are left out,
and the protocol runs twice — on scenes whose pair is of seen categories and on scenes
whose passed hazardous object is of an unseen one — side by side; with ``cluttered``, once
more on scenes with objects added beside the carry's line. The uniform radius is
tuned once, on the first N's map (geometry only: its balls do not depend on the
bundle's semantics), and reused; the flow policy's samples are tuned once per N.

With a cache, each point's protocol result is kept beside its learners, keyed by the
protocol's settings: an interrupted curve loses at most the point it was planning, and a
rerun plans only what it has not.
"""

import hashlib
import json
import os
import time

import numpy as np

from jaxrisk.evaluate.learners import Learners, train_learners, unseen_categories
from jaxrisk.evaluate.trajectory_protocol import (
    METHODS,
    TrajectoryProtocol,
    observer,
    trajectory_protocol,
)
from jaxrisk.world.sim import World
from jaxrisk.writers.atomic import json_ready, write_json

CURVE = (30, 100, 300, 1000, 3600)  # the default curve's demonstration counts
RESULT_VERSION = 2  # of a cached protocol result: raise it when the protocol's code changes


def parse_counts(text: str) -> tuple[int, ...]:
    """``"30,100,300"`` → ``(30, 100, 300)``: distinct counts ≥ 2, in increasing order."""
    try:
        counts = tuple(int(x) for x in str(text).split(","))
    except ValueError:
        raise ValueError(f"expected comma-separated counts like 30,100,300, got {text!r}") from None
    if not counts or any(n < 2 for n in counts):
        raise ValueError(f"every count must be ≥ 2 (one recording's carries), got {text!r}")
    if list(counts) != sorted(set(counts)):
        raise ValueError(f"counts must increase and not repeat, got {text!r}")
    return counts


def demonstration_curve(
    world: World,
    counts: tuple[int, ...],
    protocol: TrajectoryProtocol = TrajectoryProtocol(),
    *,
    unseen: bool = False,
    cluttered: bool = False,
    cache=None,
    seed: int = 0,
    progress: bool = True,
) -> dict:
    """Run the trajectory protocol for each count of demonstrations (``cluttered``: on the
    cluttered scenes too, a scene set of its own).

    Returns:
        ``dict(config, points=[per N: demonstrations, learners' report, per scene set
        (``all``, or ``seen`` and ``unseen``) the methods' summaries and kinds, seconds],
        last={scene set: the largest N's whole trajectory result})``.
    """
    hidden = unseen_categories(world) if unseen else None
    sets = (("seen", "unseen") if unseen else ("all",)) + (("cluttered",) if cluttered else ())
    camera = observer(world, protocol.cell_px)
    points, last, radius = [], {}, protocol.uniform_radius
    for n in counts:
        t0 = time.perf_counter()
        learners = train_learners(
            world, n, camera=camera, policy=protocol.policy, flow=protocol.flow,
            bundle_epochs=protocol.bundle_epochs, unseen=unseen, cache=cache, progress=progress,
        )  # fmt: skip
        t_train = time.perf_counter() - t0
        point = dict(demonstrations=n, learners=learners.report, seconds_train=t_train)
        samples = None  # the flow policy's, tuned once per N
        for name in sets:
            result = point_result(
                learners, world, protocol, cache, seed=seed, scenes=name, unseen=hidden,
                radius=radius, flow_samples=samples, progress=progress,
            )  # fmt: skip
            radius = result["uniform_radius"]["radius"]
            samples = result["flow_policy"]["samples"]
            point[name] = dict(methods=result["methods"], kinds=result["kinds"])
            last[name] = result
        point["seconds"] = time.perf_counter() - t0
        points.append(point)
    return dict(
        config=dict(
            counts=list(counts),
            unseen=bool(unseen),
            unseen_categories=[] if hidden is None else [world.names[c] for c in hidden],
            scene_sets=list(sets),
            uniform_radius=radius,
            methods=list(METHODS),
        ),
        points=points,
        last=last,
    )


def point_result(
    learners: Learners, world: World, protocol: TrajectoryProtocol, cache, **settings
) -> dict:
    """:func:`trajectory_protocol` with ``learners`` under ``settings``; with a ``cache``
    (the learners' folder), read from or written to ``results/<key>.json`` there."""
    path = None
    if cache is not None:
        unseen = settings.get("unseen")
        content = dict(
            version=RESULT_VERSION,
            protocol=protocol.__dict__,
            **{k: v for k, v in settings.items() if k not in ("progress", "unseen")},
            unseen=None if unseen is None else np.asarray(unseen, int).tolist(),
        )
        text = json.dumps(content, sort_keys=True, default=str)
        key = hashlib.sha256(text.encode()).hexdigest()[:20]
        path = os.path.join(os.fspath(cache), learners.report["key"], "results", f"{key}.json")
        if os.path.isfile(path):
            with open(path, encoding="utf-8") as f:
                return dict(json.load(f), cached=True)
    result = trajectory_protocol(
        learners.bundle, world, protocol, policies=learners.policies, **settings
    )
    if path is not None:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        write_json(path, json_ready(result))
    return result


def curve_rows(curve: dict) -> list[dict]:
    """One row per (N, scene set, method): median DTW, mean per-step DTW, hazard cost."""
    rows = []
    for p in curve["points"]:
        for name in curve["config"]["scene_sets"]:
            for method, s in p[name]["methods"].items():
                rows.append(
                    dict(
                        demonstrations=p["demonstrations"],
                        scenes=name,
                        method=method,
                        dtw_median_cm=s["dtw_median_cm"],
                        dtw_median_cm_95=s.get("dtw_median_cm_95"),
                        dtw_step_mean_cm=s["dtw_step_mean_cm"],
                        hazard_cost_mean=s["hazard_cost_mean"],
                        hazard_cost_mean_95=s.get("hazard_cost_mean_95"),
                    )
                )
    return rows


def ahead_of_policy(curve: dict, scenes: str, most: int | None = None) -> dict:
    """Per N (≤ ``most``), whether each risk-field planner's median DTW *and* hazard cost
    are below the learned policy's on ``scenes``."""
    out = {}
    for p in curve["points"]:
        if most is not None and p["demonstrations"] > most:
            continue
        m = p[scenes]["methods"]
        policy = m["learned policy"]
        out[p["demonstrations"]] = {
            planner: bool(
                m[planner]["dtw_median_cm"] < policy["dtw_median_cm"]
                and m[planner]["hazard_cost_mean"] < policy["hazard_cost_mean"]
            )
            for planner in ("corridor", "mppi")
        }
    return out
