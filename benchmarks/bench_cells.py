"""Cell-level scoring for world-model frames: ``resolution="cells"`` beside ``grid``.

Part 1 — b = 16 rollouts × t = 8 *varying* 224 × 224 frames (14 × 14 feature grid, a new
synthetic scene per rollout, the held object moving), ``paper()`` weights (random; 338
categories × 5 centroids = 1,690), m = 1, P75, ``frames_per_chunk=8``, values only:
frames/s of ``grid`` and ``cells`` with the network and with the centroid likelihood, the
frame-value error of ``cells`` against ``grid`` (same likelihood) and the rankings'
agreement. The bound the exact nearest-centroid search sets: 196 cells × 1,690
centroids × 1,024 features × 2 flops per frame at the float32 dot rate measured here (a
[196 × 1,024] · [1,024 × 1,690] matmul). Then the approximate search
(``ScoreConfig(search="shortlist")``, its defaults) beside the exact one with the centroid
likelihood on cells: frames/s on the same batch (``frames_per_chunk`` 8 and 4, timed in
alternating rounds), and on 40 batches of their own scenes
(seeds apart from the tuning stream the defaults were chosen on) the frame-value error,
Spearman's ρ per batch and how often both pick the same safest rollout (a 95 % Wilson
interval).

Part 2 — the embedded trained bundle on the synthetic world (64 rollouts × 8 frames,
96 × 128, 12 × 16 cells, the demo's P99): the same comparison on the demo's kind of scene,
and the shortlist search there (its 64 features are no more than its 64 directions: the
blocks' cosines are exact, only the shortlist approximates).

    python benchmarks/bench_cells.py           # ~5 min on 2 cores
    python benchmarks/bench_cells.py --quick   # small shapes, a smoke run of the script
"""

import dataclasses
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_core import cpu_name, median_time, paper_bundle, quick_args  # noqa: E402
from bench_map import timed  # noqa: E402
from bench_plan import _rank_agreement, rollout_scenes, world_rollouts  # noqa: E402


def dot_rate(c: int, cells: int, centroids: int, repeats: int) -> float:
    """float32 flop/s of the nearest-centroid matmul [cells × c] · [c × centroids]."""
    import jax
    import jax.numpy as jnp

    rng = np.random.default_rng(0)
    a = jnp.asarray(rng.normal(size=(cells * 8, c)).astype(np.float32))  # 8 frames at once
    b = jnp.asarray(rng.normal(size=(c, centroids)).astype(np.float32))
    f = jax.jit(lambda a, b: jnp.max(a @ b, axis=-1))
    jax.block_until_ready(f(a, b))
    secs = median_time(lambda: jax.block_until_ready(f(a, b)), repeats)
    return 2.0 * a.shape[0] * c * centroids / secs


def compare(args, rows, bundle, label, feats, depth, valid, pos, k, base, shortlist=False):
    """Each likelihood on grid and cells (cells against grid); with ``shortlist``, the
    centroid likelihood on cells with the shortlist search too (against the exact)."""
    import jax

    from jaxrisk import Scorer, held_objects

    n, t = feats.shape[:2]
    modes = {}
    for likelihood in ("network", "centroids"):
        for resolution in ("grid", "cells"):
            modes[likelihood, resolution] = dataclasses.replace(
                base, likelihood=likelihood, resolution=resolution
            )
    if shortlist:
        modes["centroids", "cells, shortlist"] = dataclasses.replace(
            modes["centroids", "cells"], search="shortlist"
        )
    results = {}
    for (likelihood, resolution), config in modes.items():
        scorer = Scorer(bundle, config)
        held = held_objects(scorer.bundle, names=["solo cup"])

        def call(scorer=scorer, held=held):
            out = scorer(feats, depth, held, intrinsics=k, held_position=pos, valid=valid)
            return jax.block_until_ready(out)

        compile_s, secs = timed(call, args.repeats)
        results[likelihood, resolution] = got = call()
        note = ""
        if resolution != "grid":
            against = "grid" if resolution == "cells" else "cells"
            ref = results[likelihood, against]
            err = np.abs(np.asarray(got.frame_values) - np.asarray(ref.frame_values))
            agree = _rank_agreement(
                np.asarray(ref.trajectory_values[:, 0]), np.asarray(got.trajectory_values[:, 0])
            )
            note = (
                f"vs {against}: frame value error p50 {np.median(err):.4f} p99 "
                f"{np.percentile(err, 99):.4f} max {err.max():.4f}; {agree}"
            )
        rows.append(
            (
                f"{n}×{t} {label}: {likelihood}, {resolution}",
                f"{n * t / secs:,.0f} frames/s",
                f"compile {compile_s:.1f} s",
                note,
            )
        )


def search_accuracy(bundle, exact, approx, batches: int, b: int, t: int, grid, size, seed: int):
    """The shortlist search against exact on ``batches`` batches of ``b`` rollouts × ``t``
    frames (a new scene per rollout, seeds from ``seed``): per frame the value error, per
    batch Spearman's ρ of the trajectory values and whether the safest rollout is the same.
    """
    from scipy.stats import spearmanr

    from jaxrisk import Scorer, held_objects

    scorers = [Scorer(bundle, config) for config in (exact, approx)]
    held = held_objects(bundle, names=["solo cup"])
    rng = np.random.default_rng(seed)
    errors, rhos, same = [], [], []
    for i in range(batches):
        feats, depth, k, pos = rollout_scenes(bundle, b, t, grid, size, seed=seed + b * i)
        pos = pos + rng.normal(scale=0.1, size=pos.shape).astype(np.float32)
        ref, got = (s(feats, depth, held, intrinsics=k, held_position=pos) for s in scorers)
        errors.append(np.abs(np.asarray(got.frame_values) - np.asarray(ref.frame_values)))
        ref_t, got_t = (np.asarray(r.trajectory_values[:, 0]) for r in (ref, got))
        rhos.append(spearmanr(ref_t, got_t).statistic)
        same.append(np.argmin(ref_t) == np.argmin(got_t))
    return dict(
        error=np.concatenate([e.ravel() for e in errors]), rho=np.array(rhos), same=np.array(same)
    )


def wilson(hits: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson interval of a proportion ``hits / n``."""
    p = hits / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def section_search(args, rows, bundle, feats, depth, pos, k, base, b, t, grid, size) -> None:
    """The shortlist search beside the exact one: frames/s on the batch above, accuracy on
    ``SEARCH_BATCHES`` batches of their own scenes."""
    import jax

    from jaxrisk import Scorer, held_objects

    exact = dataclasses.replace(base, likelihood="centroids", resolution="cells")
    approx = dataclasses.replace(exact, search="shortlist")
    # on the device first: a 100 MB copy per call would be most of the shortlist's time
    feats, depth, pos = (jax.device_put(x) for x in (feats, depth, pos))
    configs = {}
    for chunk in (base.frames_per_chunk, SEARCH_CHUNK):
        for name, config in (("exact", exact), ("shortlist", approx)):
            configs[name, chunk] = dataclasses.replace(config, frames_per_chunk=chunk)
    calls, compile_s = {}, {}
    for key, config in configs.items():
        scorer = Scorer(bundle, config)
        held = held_objects(scorer.bundle, names=["solo cup"])

        def call(scorer=scorer, held=held):
            out = scorer(feats, depth, held, intrinsics=k, held_position=pos)
            return jax.block_until_ready(out)

        start = time.perf_counter()
        call()
        compile_s[key] = time.perf_counter() - start
        calls[key] = call
    # alternating rounds: a host whose speed drifts moves every setting alike
    warm = {key: [] for key in calls}
    for _ in range(max(3, args.repeats)):
        for key, call in calls.items():
            start = time.perf_counter()
            call()
            warm[key].append(time.perf_counter() - start)
    secs = {key: float(np.median(v)) for key, v in warm.items()}
    batches = 4 if args.quick else SEARCH_BATCHES
    acc = search_accuracy(bundle, exact, approx, batches, b, t, grid, size, seed=SEARCH_SEED)
    err, rho, same = acc["error"], acc["rho"], acc["same"]
    lo, hi = wilson(int(same.sum()), len(same))
    frames = b * t
    for (name, chunk), sec in secs.items():
        note = f"search={name}, frames_per_chunk={chunk}"
        if name == "shortlist":
            note += (
                f" (d {approx.search_dims}, {approx.search_per_block} per block, pool "
                f"{approx.search_pool}), {secs['exact', chunk] / sec:.1f}× exact"
            )
        rows.append(
            (
                f"{b}×{t} paper(): centroids, cells, {name}",
                f"{frames / sec:,.0f} frames/s",
                f"compile {max(compile_s[name, chunk] - sec, 0.0):.1f} s",
                note,
            )
        )
    rows.append(
        (
            f"shortlist vs exact, {batches} batches × {b}×{t}",
            f"ρ mean {rho.mean():.4f}",
            f"min {rho.min():.4f}",
            f"frame value error p50 {np.median(err):.4f} p99 {np.percentile(err, 99):.4f} "
            f"max {err.max():.4f}; same safest rollout {int(same.sum())}/{len(same)} "
            f"(95 % {lo:.2f}–{hi:.2f})",
        )
    )


SEARCH_BATCHES = 40  # batches of b rollouts scored both ways for the shortlist's accuracy
SEARCH_CHUNK = 4  # frames per chunk of the second timed setting (the batch fits the caches)
SEARCH_SEED = 1_000  # their scenes: seeds apart from the batch timed above (seeds 0…b−1)


def main():
    args = quick_args(__doc__)
    import jax

    from jaxrisk import FrameQuantile, ScoreConfig
    from jaxrisk.storage.shipped import default_bundle

    rows = []
    bundle = paper_bundle(args.quick)
    b, t = (4, 2) if args.quick else (16, 8)
    size, grid = ((64, 64), (4, 4)) if args.quick else ((224, 224), (14, 14))
    feats, depth, k, pos = rollout_scenes(bundle, b, t, grid, size)
    pos = pos + np.random.default_rng(1).normal(scale=0.1, size=pos.shape).astype(np.float32)
    base = ScoreConfig(frames_per_chunk=8)
    compare(args, rows, bundle, f"{size[0]}×{size[1]} paper()", feats, depth, None, pos, k, base)
    cells = grid[0] * grid[1]
    centroids = int(np.asarray(bundle.object_lut.centroids).shape[0])
    c = int(np.asarray(bundle.object_lut.centroids).shape[1])
    rate = dot_rate(c, cells, centroids, args.repeats)
    bound = rate / (2.0 * cells * centroids * c)
    rows.append(
        (
            "nearest-centroid search bound",
            f"{bound:,.0f} frames/s",
            f"dot rate {rate / 1e9:.0f} GFLOP/s",
            f"{cells} cells × {centroids:,} centroids × {c} features × 2 flops per frame",
        )
    )
    section_search(args, rows, bundle, feats, depth, pos, k, base, b, t, grid, size)
    n, t = (8, 2) if args.quick else (64, 8)
    f2, d2, v2, p2, k2 = world_rollouts(n, t)
    world = ScoreConfig(frames_per_chunk=8, frame_stat=FrameQuantile(0.99))
    compare(args, rows, default_bundle(), "synthetic world", f2, d2, v2, p2, k2, world, True)
    cores = os.cpu_count()
    print(f"\n# cell-level scoring — {cpu_name()}, {cores} cores, jax {jax.__version__}, float32")
    for r in rows:
        print(f"{r[0]:44} {r[1]:>16}  {r[2]:20} {r[3]}")


if __name__ == "__main__":
    start = time.perf_counter()
    main()
    print(f"# {time.perf_counter() - start:.0f} s")
