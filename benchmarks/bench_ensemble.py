"""An ensemble of K likelihood networks trained as one vmapped program: its cost and spread.

Trains K = 1 and K = 5 members on the embedded default's training pairs (the synthetic
world's 1,800 recordings, cached as in ``bench_adapt.py``) with the same settings, and
reports the wall time of each (compilation included), each member's validation MSE, and
the members' spread — the standard deviation over members of the control values,
averaged over the controls — on rows they trained on, on held-out trajectories of the
trained pairs, on the held-out category pairs and on a new object (``thermos mug``: a
cup's hazards, a random feature signature) they never saw.

    python benchmarks/bench_ensemble.py --cache /tmp/adapt        # ~10 min on 2 cores
    python benchmarks/bench_ensemble.py --scoring-only            # ~2 min: the table below

``--scoring-only``: per-frame time of the scorer with the embedded default's network
(``risk="single"``) against a K-member ensemble of the same network layout (``mean``,
``upper``), in this process: 512×896 frames, 32×56 grid, m = 1, values only, compilation
timed apart, median of 9 calls; then with ``outputs="images"``, where an ensemble's call
gives both estimates' risk images and the spread.
"""

import argparse
import dataclasses
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_adapt import NEW, default_pairs, new_object  # noqa: E402
from bench_core import cpu_name, median_time, scene_batch  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "jaxrisk-adapt"))
    p.add_argument("--members", type=int, default=5)
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--scoring-only", action="store_true", help="only the per-frame cost table")
    args = p.parse_args()
    if args.scoring_only:
        return scoring(args.members)

    import jax

    from jaxrisk.train.dataset import build_pairs
    from jaxrisk.train.ensemble import spread, train_ensemble
    from jaxrisk.train.fit import TrainConfig
    from jaxrisk.train.pipeline import default_model, default_split
    from jaxrisk.train.replay import sample_rows
    from jaxrisk.world.sim import World, WorldConfig

    pairs = default_pairs(args.cache)
    held_out_mask, train_set, val_set = default_split(pairs, 0)
    sets = {
        "training rows (2,048 drawn)": sample_rows(train_set, 2048, 0),
        "held-out trajectories": val_set,
        "held-out category pairs": pairs.subset(held_out_mask),
    }
    world = World(WorldConfig(novel=(NEW,)))
    mug = build_pairs(new_object(world, 300_000, 40), seed=2, progress=False, target="closest")[0]
    sets[f"a new object ({NEW[0]})"] = mug
    cfg = dataclasses.replace(TrainConfig.synthetic(), epochs=args.epochs)
    rows, timing = {}, {}
    for k in (1, args.members):
        jax.clear_caches()
        start = time.perf_counter()
        models, history = train_ensemble(
            default_model(64), cfg, k, train_set, val_set, progress=False
        )
        timing[k] = (time.perf_counter() - start, min(min(h["val_mse"]) for h in history))
        if k > 1:
            rows = {name: spread(models, s) for name, s in sets.items()}
    print(
        f"# likelihood ensemble — {cpu_name()}, {os.cpu_count()} cores, jax {jax.__version__}, "
        f"float32; {len(train_set)} training rows, batch {cfg.batch_size}, {cfg.epochs} epochs"
    )
    for k, (seconds, val) in timing.items():
        print(
            f"K = {k}: {seconds:7.1f} s to train (compilation included), best member val MSE "
            f"{val:.5f}"
        )
    print(f"{'rows':36} {'count':>6} {'spread mean':>12} {'median':>8} {'90th pct':>9}")
    for name, s in rows.items():
        print(
            f"{name:36} {len(s):6d} {s.mean():12.4f} {np.median(s):8.4f} "
            f"{np.percentile(s, 90):9.4f}"
        )


def scoring(members: int, frames: int = 8) -> None:
    import jax
    from flax import nnx

    from jaxrisk import ModelBundle, ScoreConfig, Scorer, held_objects
    from jaxrisk.core.likelihood import RiskField
    from jaxrisk.storage.shipped import default_bundle

    single = default_bundle()
    nets = [RiskField(single.config, rngs=nnx.Rngs(i)) for i in range(members)]
    ensemble = ModelBundle.create(single.model, single.object_lut, single.risk_lut, members=nets)
    feats, depth, k, pos = scene_batch(single, 1, frames, (32, 56), (512, 896), 1)
    rows = []
    for name, bundle, risk, outputs in (
        ("one network (risk=single)", single, "single", "values"),
        (f"K = {members}, risk=mean", ensemble, "mean", "values"),
        (f"K = {members}, risk=upper", ensemble, "upper", "values"),
        ("one network, images", single, "single", "images"),
        (f"K = {members}, images (mean+upper)", ensemble, "upper", "images"),
    ):
        scorer = Scorer(bundle, ScoreConfig(risk=risk, outputs=outputs))

        def call(s=scorer):
            out = s(
                feats, depth, held_objects(s.bundle, ["solo cup"]), intrinsics=k, held_position=pos
            )
            jax.block_until_ready(out.trajectory_values)

        start = time.perf_counter()
        call()
        compile_s = time.perf_counter() - start
        rows.append((name, compile_s, median_time(call, 9) / frames))
    print(
        f"# ensemble scoring — {cpu_name()}, {os.cpu_count()} cores, jax {jax.__version__}, "
        f"float32; b = 1, t = {frames}, 512×896, grid 32×56, m = 1"
    )
    print(f"{'scorer':32} {'first call s':>12} {'ms / frame':>11} {'× one':>6}")
    for i, (name, c, per) in enumerate(rows):
        base = rows[0 if i < 3 else 3][2]  # images rows against one network with images
        print(f"{name:32} {c:12.2f} {1e3 * per:11.2f} {per / base:6.2f}")


if __name__ == "__main__":
    main()
