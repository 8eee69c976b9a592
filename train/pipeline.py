"""End to end: recordings → a trained bundle, and the synthetic world → the default bundle.

Steps: read → trajectories, central objects, distances, CDFs, exact Bézier fits, feature
pairs (:mod:`.dataset`) → split by trajectory → train the likelihood (:mod:`.fit`) →
object LUT by k-means over every seen object feature → risk LUT (a ratings CSV or the
graded offline default, :mod:`jaxrisk.prior.grades`) → save the bundle with its training record.
"""

import dataclasses
import json
import os
import time

import numpy as np

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.likelihood import RiskFieldConfig
from jaxrisk.core.prior import category_index
from jaxrisk.prior.attributes import SUPPORT
from jaxrisk.prior.calibration import approaches_from_records, prior_outputs
from jaxrisk.prior.calibration import calibrate_prior as calibrate
from jaxrisk.prior.grades import graded_risk_lut
from jaxrisk.prior.ratings import risk_lut_from_csv
from jaxrisk.readers.recording import read_recording
from jaxrisk.storage.bundles import save_bundle
from jaxrisk.storage.shipped import DEFAULT_RECORDINGS, check_bundle_output
from jaxrisk.train import fit
from jaxrisk.train.dataset import (
    PairSet,
    ViewSample,
    build_pairs,
    object_views,
    split_by_pairs,
    split_by_trajectory,
)
from jaxrisk.train.hazard_metrics import hazard_spearman
from jaxrisk.train.object_lut import build_object_lut
from jaxrisk.train.replay import REPLAY_FILE, replay_file
from jaxrisk.world.demonstrator import recording
from jaxrisk.world.sim import World, WorldConfig
from jaxrisk.writers.atomic import json_number
from jaxrisk.writers.progress import bar

VIEWS_PER_CATEGORY = 64  # object LUT: views of each category kept from the recordings


def _record(cfg: fit.TrainConfig, history: list[dict], **data) -> dict:
    """The training record a bundle carries: the optimisation config and a data summary."""
    vals = [h["val_mse"] for h in history if h["val_mse"] is not None]
    best = min(vals) if vals else None
    return dict(config=dataclasses.asdict(cfg), epochs_run=len(history), best_val_mse=best, **data)


def train_on_recordings(
    paths: list[str],
    out: str,
    *,
    ratings: str | None = None,
    ratings_held: str = "object_a",
    ratings_duplicates: str | None = None,
    max_distance: float = 0.5,
    heads: int = 8,
    target: str = "frames",
    train_cfg: fit.TrainConfig | None = None,
    checkpoints: str | None = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
    ensemble: int = 1,
    calibrate_prior: bool = False,
) -> dict:
    """Train a bundle on recordings and save it to ``out``; returns a summary.

    ``ensemble`` > 1 trains that many networks at once (:mod:`jaxrisk.train.ensemble`) and
    stores them all (``ScoreConfig.risk`` ``mean``/``upper``); the validation MSE in the
    record is then the members' mean.

    ``ratings_held`` names the ratings CSV column of the held object and
    ``ratings_duplicates`` what a pair rated more than once gets (see
    :func:`jaxrisk.prior.ratings.risk_lut_from_csv`); ``target`` what each trajectory's CDF
    is of (:func:`jaxrisk.train.dataset.build_pairs`). ``calibrate_prior``: update the risk
    LUT by the recordings' closest approaches (:mod:`jaxrisk.prior.calibration`);
    every bundle keeps the approaches (``approaches.csv``) so it can be calibrated later.
    """
    if resume and checkpoints is None:
        raise ValueError("--resume continues from --checkpoints DIR/last: give --checkpoints")
    if not isinstance(ensemble, int) or ensemble < 1:
        raise ValueError(f"--ensemble must be an integer ≥ 1, got {ensemble!r}")
    check_bundle_output(out, overwrite, checkpoints)
    train_cfg = train_cfg or fit.TrainConfig()
    seed = train_cfg.seed
    recs = [read_recording(r) for r in bar(paths, desc="read", enabled=progress)]
    pairs, records = build_pairs(
        recs, max_distance=max_distance, seed=seed, progress=progress, target=target
    )
    train_mask, val_mask = split_by_trajectory(pairs.trajectory, 0.2, seed)
    c = pairs.held.shape[1]
    if heads < 1 or c % heads:
        raise ValueError(f"--heads must be ≥ 1 and divide the feature width c = {c}, got {heads}")
    seen = sorted({c for r in recs for c in r.categories})
    if ratings:  # read before training: a bad table fails before the epochs, not after
        risk = risk_lut_from_csv(
            ratings, tuple(seen), held=ratings_held, duplicates=ratings_duplicates
        )
    else:
        risk = graded_risk_lut()
        for cat in seen:
            category_index(risk.names, cat)  # unknown categories: error with close matches
    model_cfg = RiskFieldConfig(features=c, heads=heads, max_distance=max_distance)
    fit.check_training_budget(model_cfg, train_cfg, int(np.sum(train_mask)), ensemble)
    members = None
    if ensemble > 1:  # K networks as one vmapped program; the first scores risk="single"
        from jaxrisk.train.ensemble import train_ensemble

        members, per_member = train_ensemble(
            model_cfg,
            train_cfg,
            ensemble,
            pairs.subset(train_mask),
            pairs.subset(val_mask),
            checkpoint_dir=checkpoints,
            resume=resume,
            progress=progress,
        )
        model = members[0]
        history = [
            dict(
                h,
                train_mse=float(np.mean(h["train_mse"])),
                val_mse=None if h["val_mse"] is None else float(np.mean(h["val_mse"])),
            )
            for h in per_member
        ]
    else:
        model, history = fit.train(
            model_cfg,
            train_cfg,
            pairs.subset(train_mask),
            pairs.subset(val_mask),
            checkpoint_dir=checkpoints,
            resume=resume,
            progress=progress,
        )
    names = risk.names
    views = object_views(recs)
    canonical = {names[category_index(names, k)]: np.stack(v) for k, v in views.items()}
    lut, _ = build_object_lut(canonical, names, k=5, seed=seed)
    risk, prior_files, calibration = prior_outputs(
        risk, approaches_from_records(records), lut, calibrate_prior, seed
    )
    summary = dict(
        recordings=len(recs),
        trajectory_pairs=sum(r.ctrl is not None and r.cdf is not None for r in records),
        training_rows=int(train_mask.sum()),
        validation_rows=int(val_mask.sum()),
        categories_with_centroids=len(set(np.asarray(lut.category).tolist())),
        categories=len(names),
        target=target,
        ensemble=ensemble,
    )
    if calibration is not None:
        summary["prior_calibration"] = calibration.record()
    training = _record(train_cfg, history, **summary)
    # a replay sample of the training rows, and validation rows to measure drift on
    replay = replay_file(pairs.subset(train_mask), pairs.subset(val_mask), seed)
    save_bundle(
        out,
        ModelBundle.create(model, lut, risk, training, members=members),
        overwrite=overwrite,
        files={REPLAY_FILE: replay, **prior_files},
    )
    return training


def default_model(features: int = 64) -> RiskFieldConfig:
    """The default bundle's network: the original layout at synthetic-feature width, with
    the original's dropout 0.1 (measured: held-out pairs ρ +0.01…0.05 over none)."""
    return RiskFieldConfig(
        features=features, heads=4, layers=2, projection=32, hidden=64, dropout=0.1
    )


def default_split(pairs: PairSet, seed: int) -> tuple[np.ndarray, PairSet, PairSet]:
    """The default bundle's split: a row mask of the 10 % held-out category pairs, and the
    rest split by trajectory into training (80 %) and validation (20 %) rows."""
    held_out_pairs = split_by_pairs(pairs.held_category, pairs.scene_category, 0.1, seed)
    rest = pairs.subset(~held_out_pairs)
    tr, va = split_by_trajectory(rest.trajectory, 0.2, seed)
    return held_out_pairs, rest.subset(tr), rest.subset(va)


def build_default(
    out: str,
    *,
    recordings: int = DEFAULT_RECORDINGS,
    seed: int = 0,
    train_cfg: fit.TrainConfig | None = None,
    progress: bool = True,
    overwrite: bool = True,
    target: str = "closest",
    demonstrator: str = "own",
    calibrate_prior: bool = False,
) -> dict:
    """Build the default bundle from the synthetic world into ``out``; return the report.

    Holds out 10 % of category pairs and 20 % of the remaining trajectories, trains a small
    likelihood, builds the object LUT by k-means over the recordings' own views of each
    category (a category no recording shows has no centroid), uses the graded offline
    risk LUT as the LLM's table — calibrated by the demonstrations with
    ``calibrate_prior`` (:mod:`jaxrisk.prior.calibration`; measured either way, the
    report says which the bundle holds) — and writes ``train_report.json`` (timings,
    Spearman ρ, sizes) inside the bundle. ``demonstrator``: whose table the world's
    demonstrator follows (``own``: its own; ``prior``: the graded table itself).
    """
    check_bundle_output(out, overwrite, embedded=True)
    t0 = time.perf_counter()
    world = World(WorldConfig(seed=seed), demonstrator)
    simulated = [0.0]
    views = ViewSample(VIEWS_PER_CATEGORY, seed)

    def recordings_one_by_one():  # simulated as the pipeline reads them: memory stays flat
        for i in bar(range(recordings), desc="simulate + pipeline", enabled=progress):
            start = time.perf_counter()
            rec = recording(world, i)[0]
            simulated[0] += time.perf_counter() - start
            views.add(rec)
            yield rec

    pairs, records = build_pairs(
        recordings_one_by_one(), max_distance=0.5, seed=seed, progress=False, target=target
    )
    t_pipe = time.perf_counter()
    t_sim = t0 + simulated[0]
    held_out_pairs, train_set, val_set = default_split(pairs, seed)
    # the network's seed follows the world's (it was 0 for every world seed before)
    cfg = train_cfg or dataclasses.replace(fit.TrainConfig.synthetic(), seed=seed)
    model, history = fit.train(
        default_model(world.cfg.features), cfg, train_set, val_set, progress=progress
    )
    t_train = time.perf_counter()
    names = world.names
    hazard = lambda a, b: world.hazard[names.index(a), names.index(b)]  # noqa: E731
    held_out = pairs.subset(held_out_pairs)
    rho_traj, n_traj = hazard_spearman(model, val_set, hazard, exclude=SUPPORT)
    rho_pairs, n_pairs = hazard_spearman(model, held_out, hazard, exclude=SUPPORT)
    clearance = {}  # the α = 0.05 clearance, the model's and the targets' own (the ceiling)
    for name, items in (("trajectories", val_set), ("pairs", held_out)):
        for who, m in (("spearman", model), ("ceiling", None)):
            clearance[f"{who}_clearance_held_out_{name}"] = hazard_spearman(
                m, items, hazard, exclude=SUPPORT, statistic="clearance", max_distance=0.5
            )[0]
    lut, notes = build_object_lut(views.views(), names, k=5, seed=seed)
    # the bundle's prior is the graded offline table — the language model's answer — never
    # the demonstrator's; calibration reads the demonstrations' approaches only
    approaches = approaches_from_records(records)
    calibration = calibrate(graded_risk_lut(), approaches, lut, seed=seed)
    risk, prior_files, _ = prior_outputs(graded_risk_lut(), approaches, lut, calibrate_prior, seed)
    data = dict(
        recordings=recordings,
        trajectory_pairs=len(records),
        training_rows=len(train_set),
        validation_rows=len(val_set),
        held_out_pair_rows=int(held_out_pairs.sum()),
        target=target,
        data=f"synthetic world (jaxrisk.world), seed {seed}, demonstrator {demonstrator}",
        demonstrator=demonstrator,
        prior="graded offline table, calibrated" if calibrate_prior else "graded offline table",
    )
    if calibrate_prior:
        data["prior_calibration"] = calibration.record()
    bundle = ModelBundle.create(model, lut, risk, _record(cfg, history, **data))
    report = dict(
        data,
        calibration=calibration.record(),
        prior_hazard_spearman=prior_agreement(world, graded_risk_lut(), calibration.table),
        final_val_mse=history[-1]["val_mse"],
        best_val_mse=min(h["val_mse"] for h in history),
        spearman_held_out_trajectories=rho_traj,
        items_held_out_trajectories=n_traj,
        spearman_held_out_pairs=rho_pairs,
        items_held_out_pairs=n_pairs,
        spearman_distance_m=0.15,
        **clearance,
        clearance_alpha=0.05,
        seconds_simulate=t_sim - t0,
        seconds_pipeline=t_pipe - t_sim,
        seconds_train=t_train - t_pipe,
        object_lut_notes=notes,
        train_config=dataclasses.asdict(cfg),
    )
    report["seconds_total"] = time.perf_counter() - t0
    files = {
        "train_report.json": _json(report),
        REPLAY_FILE: replay_file(train_set, held_out, seed),  # for jaxrisk adapt
        **prior_files,
    }
    save_bundle(out, bundle, overwrite=overwrite, files=files)
    report["bundle_bytes"] = dir_size(out)
    return report


def world_bundle(
    world: World,
    recordings: list[int],
    *,
    demonstrations: int,
    validation: np.ndarray,
    train_cfg: fit.TrainConfig,
    progress: bool = True,
) -> tuple[ModelBundle, dict]:
    """A bundle trained on the first ``demonstrations`` carries of the world's
    ``recordings`` (two carries each, numbered in order), the carries flagged in
    ``validation`` (``[demonstrations]`` bool) held out for early stopping; the object LUT
    from the same recordings' views, the graded offline table as the prior. Returns the
    bundle and a report (sizes, validation MSE, epochs run, seconds)."""
    validation = np.asarray(validation, bool)
    if validation.shape != (demonstrations,):
        raise ValueError(
            f"validation must be [{demonstrations}] bools, got shape {validation.shape}"
        )
    t0 = time.perf_counter()
    views = ViewSample(VIEWS_PER_CATEGORY, world.cfg.seed)
    shown = world.demonstrator if isinstance(world.demonstrator, str) else "table"

    def simulated():
        for r in bar(recordings, desc="simulate + pipeline", enabled=progress):
            rec = recording(world, r)[0]
            views.add(rec)
            yield rec

    pairs, _ = build_pairs(
        simulated(), max_distance=0.5, seed=world.cfg.seed, progress=False, target="closest"
    )
    used = pairs.trajectory < demonstrations
    held_out = used & validation[np.minimum(pairs.trajectory, demonstrations - 1)]
    train_set, val_set = pairs.subset(used & ~held_out), pairs.subset(held_out)
    if len(train_set) == 0 or len(val_set) == 0:
        raise ValueError(
            f"{demonstrations} demonstrations gave {len(train_set)} training and "
            f"{len(val_set)} validation rows: too few carries past an object"
        )
    t_pipe = time.perf_counter()
    model, history = fit.train(
        default_model(world.cfg.features), train_cfg, train_set, val_set, progress=progress
    )
    lut, _ = build_object_lut(views.views(), world.names, k=5, seed=world.cfg.seed)
    data = dict(
        recordings=len(recordings),
        demonstrations=demonstrations,
        training_rows=len(train_set),
        validation_rows=len(val_set),
        target="closest",
        data=f"synthetic world (jaxrisk.world), seed {world.cfg.seed}, demonstrator {shown}",
        demonstrator=shown,
        prior="graded offline table",
    )
    bundle = ModelBundle.create(model, lut, graded_risk_lut(), _record(train_cfg, history, **data))
    report = dict(
        data,
        best_val_mse=min(h["val_mse"] for h in history),
        epochs_run=len(history),
        best_epoch=int(np.argmin([h["val_mse"] for h in history])) + 1,
        validation_carries=sorted(int(t) for t in np.unique(val_set.trajectory)),
        seconds_pipeline=t_pipe - t0,
        seconds_train=time.perf_counter() - t_pipe,
    )
    return bundle, report


def prior_agreement(world: World, llm, calibrated) -> dict:
    """Spearman ρ of the LLM table and of the calibrated one with the demonstrator's own
    hazard over movable pairs — measured after the fact, never an input to either."""
    from jaxrisk.world.own_table import table_agreement

    movable = np.array([n.lower() not in SUPPORT for n in world.names])
    truth = 1.0 - world.hazard
    return dict(
        llm=table_agreement(np.asarray(llm.p_safe), truth, movable),
        calibrated=table_agreement(np.asarray(calibrated.p_safe), truth, movable),
    )


def _json(report: dict) -> str:
    return json.dumps(_numbers(report), indent=1, allow_nan=False) + "\n"


def _numbers(x):
    if isinstance(x, dict):
        return {k: _numbers(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_numbers(v) for v in x]
    return json_number(x) if isinstance(x, float) else x


def dir_size(path: str) -> int:
    return sum(os.path.getsize(os.path.join(r, f)) for r, _, fs in os.walk(path) for f in fs)
