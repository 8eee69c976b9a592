"""Adapting a bundle to new demonstrations: the pipeline, the new categories' LUT rows and
the likelihood's continuation (:mod:`.adapt`), with a report (``jaxrisk adapt``)."""

import dataclasses
import time
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.prior import MISSING_PAIR, NEUTRAL, ObjectLUT, RiskLUT
from jaxrisk.prior.calibration import approaches_from_records, prior_outputs
from jaxrisk.train.adapt import adapt_likelihood, mse
from jaxrisk.train.adapt_config import AdaptConfig
from jaxrisk.train.dataset import build_pairs


def new_categories(bundle: ModelBundle, recs) -> list[str]:
    """Categories of ``recs`` the bundle does not list (case-insensitively), in order seen."""
    known = {n.lower() for n in bundle.categories}
    seen: dict[str, str] = {}
    for c in (c for r in recs for c in r.categories):
        if c.lower() not in known:
            seen.setdefault(c.lower(), c)
    return list(seen.values())


def extend_luts(
    bundle: ModelBundle, recs, added: list[str], ratings: str | None = None, seed: int = 0
) -> tuple[ObjectLUT, RiskLUT, int]:
    """The bundle's LUTs with ``added`` categories: their centroids from ``recs``' views
    and, from ``ratings``, the rows naming one of them; returns the LUTs and the rated
    pairs taken from ``ratings``."""
    from jaxrisk.prior.ratings import risk_lut_from_csv
    from jaxrisk.train.dataset import object_views
    from jaxrisk.train.object_lut import build_object_lut

    old, risk = bundle.object_lut, bundle.risk_lut
    names = (*old.names, *added)
    q, q2 = len(old.names), len(names)
    cents, cats = np.asarray(old.centroids), np.asarray(old.category)
    if added:
        views = {k: v for k, v in object_views(recs).items() if k in added}
        lut, _ = build_object_lut(views, added, k=5, seed=seed)
        cents = np.concatenate([cents, np.asarray(lut.centroids)])
        cats = np.concatenate([cats, q + np.asarray(lut.category)])
    p = np.full((q2, q2), NEUTRAL, np.float32)
    reason = np.full((q2, q2), MISSING_PAIR, np.int32)
    p[:q, :q], reason[:q, :q] = np.asarray(risk.p_safe), np.asarray(risk.reason)
    vocab, taken = list(risk.reasons), 0
    if ratings and added:
        table = risk_lut_from_csv(ratings, names, unknown="skip")
        tp, tr = np.asarray(table.p_safe), np.asarray(table.reason)
        new = np.zeros((q2, q2), bool)
        new[q:], new[:, q:] = True, True
        for i, j in zip(*np.nonzero(new & (tr != MISSING_PAIR)), strict=True):
            why = table.reasons[tr[i, j]] if tr[i, j] >= 0 else None
            if why is not None and why not in vocab:
                vocab.append(why)
            p[i, j], reason[i, j] = tp[i, j], vocab.index(why) if why else -1
            taken += 1
    palette = risk.palette
    if palette and len(vocab) > len(risk.reasons):
        fresh = dataclasses.replace(risk, reasons=tuple(vocab), palette=()).colours()
        palette = (*palette, *fresh[len(palette) :])
    ObjectLUT.create(cents, cats, names)  # validates; the old centroids stay bit for bit:
    object_lut = ObjectLUT(jnp.asarray(cents), jnp.asarray(cats, jnp.int32), names)
    risk_lut = RiskLUT(jnp.asarray(p), jnp.asarray(reason), names, tuple(vocab), palette)
    return object_lut, risk_lut, taken


def adapt_members(bundle: ModelBundle, model, new, replay, cfg: AdaptConfig, progress: bool):
    """An ensemble's members adapted one after another (one compiled epoch: the same
    shapes), member ``k`` with seed ``cfg.seed + k`` — its own data order; the member that
    is the bundle's network (the first, as ``jaxrisk train --ensemble`` stores them) is
    ``model``, adapted once. None for a bundle without an ensemble."""
    if bundle.members is None:
        return None
    graphdef, stack = bundle.members.graphdef, bundle.members.params
    single = jax.tree.leaves(bundle.likelihood.params)
    out = []
    for k in range(bundle.ensemble_size):
        params = jax.tree.map(lambda x, k=k: x[k], stack)
        if all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(params), single, strict=True)):
            out.append(model)
            continue
        step = dataclasses.replace(cfg, seed=cfg.seed + k)
        member = nnx.merge(graphdef, params)
        out.append(adapt_likelihood(member, new, replay, step, progress=progress)[0])
    return out


def adapt_bundle(
    bundle: ModelBundle,
    recs,
    *,
    replay=None,
    held_out=None,
    ratings: str | None = None,
    cfg: AdaptConfig = AdaptConfig(),
    progress: bool = True,
    approaches=None,
    calibration: dict | None = None,
    calibrate_prior: bool = False,
) -> tuple[ModelBundle, dict]:
    """``bundle`` adapted to the recordings ``recs``; returns it and a report.

    Args:
        bundle: the bundle to start from (not modified).
        recs: :class:`~jaxrisk.readers.recording.Recording` s of the new demonstrations.
        replay: rows of the bundle's training pairs to mix in (``read_replay``).
        held_out: rows the bundle never trained on, where the drift is measured.
        ratings: a ratings CSV for the new categories' pairs.
        cfg: the optimisation settings.
        approaches: the bundle's stored closest approaches (``read_approaches``); the new
            recordings' are added to them (``report["prior_files"]`` holds the file).
        calibration: the bundle's stored calibration (``read_calibration``): its LLM table
            is where a new calibration starts.
        calibrate_prior: calibrate the risk LUT by every approach, old and new
            (:mod:`jaxrisk.prior.calibration`).

    An ensemble bundle's members are adapted too (:func:`adapt_members`), and the report
    gives each member's new-row and held-out MSE after.

    Raises:
        ValueError: the recordings give no training pair, or features of another width.
    """
    start = time.perf_counter()
    training = dict(bundle.training or {})
    target = training.get("target", "frames")
    new, records = build_pairs(
        recs,
        max_distance=bundle.config.max_distance,
        seed=cfg.seed,
        progress=False,
        target=target,
    )
    if new.held.shape[1] != bundle.config.features:
        raise ValueError(
            f"the recordings' features have c = {new.held.shape[1]}, the bundle's network "
            f"takes c = {bundle.config.features}: record with the bundle's backbone"
        )
    added = new_categories(bundle, recs)

    if ratings:  # a malformed table fails now, not after the adaptation ran
        from jaxrisk.prior.ratings import read_ratings

        read_ratings(ratings)

    def train():  # on its own modules: the main thread reads bundle.model meanwhile
        begin = time.perf_counter()
        out = adapt_likelihood(bundle.likelihood.module(), new, replay, cfg, progress=progress)
        adapted = adapt_members(bundle, out[0], new, replay, cfg, progress)
        return out, adapted, time.perf_counter() - begin

    # the likelihood compiles and trains while the LUTs are extended and measured (2 cores)
    with ThreadPoolExecutor(1) as pool:
        training_run = pool.submit(train)
        t_train = time.perf_counter()
        object_lut, risk_lut, rated = extend_luts(bundle, recs, added, ratings, cfg.seed)
        before = {k: mse(bundle.model, v) for k, v in (("new", new), ("held_out", held_out))}
        (model, history), members, seconds_train = training_run.result()
    after = {k: mse(model, v) for k, v in (("new", new), ("held_out", held_out))}
    every = approaches_from_records(records)
    if approaches is not None:
        every = approaches + every
    llm = risk_lut
    if calibration is not None:  # a calibrated bundle: start again from the LLM's table
        q = calibration["llm_p_safe"].shape[0]
        p = np.asarray(risk_lut.p_safe).copy()
        p[:q, :q] = calibration["llm_p_safe"]
        llm = dataclasses.replace(risk_lut, p_safe=jnp.asarray(p))
    table, prior_files, calibrated = prior_outputs(
        llm, every, object_lut, calibrate_prior, cfg.seed
    )
    if calibrate_prior:
        risk_lut = table
    step = dict(
        config=dataclasses.asdict(cfg),
        recordings=len(recs),
        new_rows=len(new),
        replay_rows=0 if replay is None else len(replay),
        trajectory_pairs=len(records),
        categories_added=added,
        ratings_taken=rated,
        target=target,
        ensemble=bundle.ensemble_size,
    )
    if calibrated is not None:
        step["prior_calibration"] = calibrated.record()
        training["prior_calibration"] = calibrated.record()
    training["adaptations"] = [*training.get("adaptations", ()), step]
    adapted = ModelBundle.create(model, object_lut, risk_lut, training, members=members)
    report = dict(
        step,
        members_new_mse_after=None if members is None else [mse(m, new) for m in members],
        members_held_out_mse_after=None
        if members is None or held_out is None
        else [mse(m, held_out) for m in members],
        new_mse_before=before["new"],
        new_mse_after=after["new"],
        held_out_mse_before=before["held_out"],
        held_out_mse_after=after["held_out"],
        held_out_rows=0 if held_out is None else len(held_out),
        history=history,
        seconds_prepare=t_train - start,
        seconds_train=seconds_train,
        seconds_total=time.perf_counter() - start,
        prior_files=prior_files,
    )
    return adapted, report
