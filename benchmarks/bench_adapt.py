"""Adapting the embedded default to 5 demonstrations of an object it has never seen.

The synthetic world gets a new category, ``thermos mug``: it has a cup's hazard degrees
(open liquid) but a random feature signature, so nothing about it can be read off its
features — a new object, and every pair of it unseen. Five recordings carry it past one
object each, chosen to span its hazards (toaster … paint scraper: the new pairs); the
held-out test is 8 more recordings of each new pair (other seeds) and 40 recordings of
the mug past anything else (its other pairs). Measured, per method, Spearman ρ between the
world's hazard and the likelihood's risk at 0.15 m (the default's report statistic) over
the (trajectory, pair) items of the new pairs, of the mug's other pairs, of the default's
own held-out category pairs and of its held-out trajectories (the drift), and the wall
time (compilation included: what a user waits for). Methods: zero-shot (the default as
it is), fine-tuning alone, the anchor (L2-SP) alone, replay alone, anchor + replay
(``jaxrisk adapt``'s default) and variants, and a bundle retrained from scratch on all the
data (the default's 1,800 recordings + the 5) with the default's recipe. Last,
``jaxrisk adapt`` end to end in a fresh process, with an empty compilation
cache and with the one that run left.

    python benchmarks/bench_adapt.py --cache /tmp/adapt     # ~12 min on 2 cores
    python benchmarks/bench_adapt.py --cache /tmp/adapt --no-retrain   # ~7 min
    python benchmarks/bench_adapt.py --cli-only                         # ~20 s

The default's pairs (1,800 simulated recordings, ~4.5 min) are cached in ``--cache``.
"""

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_core import cpu_name  # noqa: E402

NEW = ("thermos mug", "cup")  # (new category, the category whose hazard degrees it has)
DEMOS, TESTS = 5, 40


def default_pairs(cache: str):
    """The default bundle's pairs (world seed 0, its recordings and target), cached."""
    from jaxrisk.storage.shipped import DEFAULT_RECORDINGS
    from jaxrisk.train.dataset import build_pairs
    from jaxrisk.train.replay import pairs_arrays, pairs_from
    from jaxrisk.world.demonstrator import recording
    from jaxrisk.world.sim import World, WorldConfig

    path = os.path.join(cache, "default_pairs.npz")
    if os.path.exists(path):
        with np.load(path) as f:
            return pairs_from(f, "all")
    os.makedirs(cache, exist_ok=True)
    world = World(WorldConfig(seed=0))
    recs = (recording(world, i)[0] for i in range(DEFAULT_RECORDINGS))
    pairs, _ = build_pairs(recs, max_distance=0.5, seed=0, progress=True, target="closest")
    arrays = pairs_arrays(pairs, "all")
    for name in ("held", "scene", "target"):  # full precision in the cache
        arrays[f"all/{name}"] = getattr(pairs, name)
    np.savez(path, **arrays)
    return pairs


def demo_partners(world, count: int) -> list[int]:
    """``count`` scene categories the new object's demonstrations pass, spanning its
    hazards (one per rating level from the riskiest, then round again), drawn with a fixed
    seed among the movable shipped categories."""
    held = world.names.index(NEW[0])
    rng = np.random.default_rng(7)
    movable = [i for i in range(world.shipped) if not world.attributes[i, world._support]]
    levels = sorted({round(float(world.hazard[held, i]), 3) for i in movable}, reverse=True)
    by_level = {
        lv: [i for i in movable if round(float(world.hazard[held, i]), 3) == lv] for lv in levels
    }
    out = []
    while len(out) < count:
        for lv in levels:
            if len(out) < count:
                out.append(int(rng.choice([i for i in by_level[lv] if i not in out])))
    return out


def new_object(world, first: int, count: int, via=None):
    from jaxrisk.world.demonstrator import recording

    held = world.names.index(NEW[0])
    return [
        recording(world, first + i, held_category=held, via_category=via)[0] for i in range(count)
    ]


def spearman(model, pairs, world) -> float:
    from jaxrisk.prior.attributes import SUPPORT
    from jaxrisk.train.hazard_metrics import hazard_spearman

    names = {n: i for i, n in enumerate(world.names)}
    hazard = lambda a, b: world.hazard[names[a], names[b]]  # noqa: E731
    return hazard_spearman(model, pairs, hazard, exclude=SUPPORT)[0]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "jaxrisk-adapt"))
    p.add_argument("--no-retrain", action="store_true", help="skip the from-scratch bundle")
    p.add_argument("--cli-only", action="store_true", help="only the fresh-process runs")
    args = p.parse_args()
    if args.cli_only:
        from jaxrisk.world.sim import World, WorldConfig

        world = World(WorldConfig(novel=(NEW,)))
        demos = [
            new_object(world, 100_000 + k, 1, v)[0]
            for k, v in enumerate(demo_partners(world, DEMOS))
        ]
        with tempfile.TemporaryDirectory() as tmp:
            times = fresh_cli(demos, tmp)
        print(f"\n# jaxrisk adapt, {DEMOS} demonstrations — {cpu_name()}, {os.cpu_count()} cores")
        print_cli(*times)
        return

    import jax

    from jaxrisk.storage.shipped import default_bundle, default_bundle_path
    from jaxrisk.train import fit
    from jaxrisk.train.adapt import adapt_likelihood
    from jaxrisk.train.adapt_bundle import adapt_bundle
    from jaxrisk.train.adapt_config import AdaptConfig
    from jaxrisk.train.dataset import build_pairs
    from jaxrisk.train.pipeline import default_model, default_split
    from jaxrisk.train.replay import read_replay
    from jaxrisk.world.sim import World, WorldConfig

    bundle = default_bundle()
    replay, _ = read_replay(default_bundle_path())
    pairs = default_pairs(args.cache)
    held_out_mask, train_set, val_set = default_split(pairs, 0)
    old_pairs = pairs.subset(held_out_mask)
    world = World(WorldConfig(novel=(NEW,)))
    partners = demo_partners(world, DEMOS)
    demos = [new_object(world, 100_000 + k, 1, via)[0] for k, via in enumerate(partners)]
    same = [
        r for k, via in enumerate(partners) for r in new_object(world, 200_000 + 100 * k, 8, via)
    ]
    others = new_object(world, 300_000, TESTS)
    build = lambda recs, s: build_pairs(
        recs, max_distance=0.5, seed=s, progress=False, target="closest"
    )[0]  # noqa: E731
    new, test_same, test_other = build(demos, 0), build(same, 1), build(others, 2)
    demo_scenes = {world.names[i] for i in partners}
    test_same = test_same.subset(np.isin(test_same.scene_category, list(demo_scenes)))
    test_other = test_other.subset(~np.isin(test_other.scene_category, list(demo_scenes)))
    rows = []

    def measure(name, model, seconds, note=""):
        rows.append(
            (
                name,
                spearman(model, test_same, world),
                spearman(model, test_other, world),
                spearman(model, old_pairs, world),
                spearman(model, val_set, world),
                seconds,
                note,
            )
        )
        print(rows[-1], flush=True)

    measure("zero-shot (the default)", bundle.model, 0.0)
    d = AdaptConfig()
    for name, cfg, rep in (
        ("fine-tune only", dataclasses.replace(d, anchor=0.0, replay=0.0), None),
        ("anchor only", dataclasses.replace(d, replay=0.0), None),
        ("replay only", dataclasses.replace(d, anchor=0.0), replay),
        ("anchor + replay (default)", d, replay),
        ("anchor ×10 + replay", dataclasses.replace(d, anchor=1e-2), replay),
        ("anchor + replay, 100 epochs", dataclasses.replace(d, epochs=100), replay),
        ("anchor + replay, with dropout", dataclasses.replace(d, dropout=True), replay),
    ):
        jax.clear_caches()  # every method pays its own compilation
        start = time.perf_counter()
        model, _ = adapt_likelihood(bundle.model, new, rep, cfg, progress=False)
        measure(name, model, time.perf_counter() - start, "incl. compilation")
    if not args.no_retrain:
        start = time.perf_counter()
        new_train = dataclasses.replace(new, trajectory=new.trajectory + pairs.trajectory.max() + 1)
        model, _ = fit.train(
            default_model(64),
            fit.TrainConfig.synthetic(),
            train_set.concat(new_train),
            val_set,
            progress=False,
        )
        measure("retrained from scratch on all data", model, time.perf_counter() - start)
    with tempfile.TemporaryDirectory() as tmp:
        times = fresh_cli(demos, tmp)
        jax.clear_caches()
        start = time.perf_counter()
        _, report = adapt_bundle(bundle, demos, replay=replay, progress=False)
        api = time.perf_counter() - start
    print(
        f"\n# adapting the default to a new object — {cpu_name()}, {os.cpu_count()} cores, "
        f"jax {jax.__version__}, float32"
    )
    print(
        f"# {DEMOS} demonstrations of '{NEW[0]}' past {sorted(demo_scenes)} ({len(new)} rows); "
        f"test: 8 recordings of each of these pairs ({len(test_same)} rows), {TESTS} of its "
        f"other pairs ({len(test_other)} rows); the default's held-out pairs "
        f"{len(old_pairs)} rows, held-out "
        f"trajectories {len(val_set)} rows; replay sample {0 if replay is None else len(replay)}"
    )
    print(
        f"{'method':36} {'new pairs':>9} {'its others':>10} {'old pairs ρ':>12} "
        f"{'old traj ρ':>11} {'seconds':>8}"
    )
    for name, a, o, b, c, s, note in rows:
        print(f"{name:36} {a:9.3f} {o:10.3f} {b:12.3f} {c:11.3f} {s:8.1f}  {note}")
    print(
        f"{'adapt_bundle (recordings in memory)':36} {'':9} {'':10} {'':12} {'':11} {api:8.1f}  "
        "pipeline + LUTs + adapt (compilation included)"
    )
    print_cli(*times)
    print(f"# new rows' MSE {report['new_mse_before']:.4f} → {report['new_mse_after']:.4f}")


def fresh_cli(demos, tmp: str) -> list[float]:
    """``jaxrisk adapt`` on the demonstrations in a fresh process, three times: with the
    compilation cache off, with an empty cache (cold) and with the one that run left
    (warm)."""
    from jaxrisk.storage.shipped import default_bundle_path
    from jaxrisk.writers.recording import write_npz

    paths = []
    for i, rec in enumerate(demos):
        paths.append(os.path.join(tmp, f"new{i}.npz"))
        write_npz(paths[-1], rec)
    env = dict(os.environ)
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    times = []
    for run in ("off", "cold", "warm"):
        env["JAXRISK_COMPILATION_CACHE"] = "off" if run == "off" else os.path.join(tmp, "xla")
        argv = [sys.executable, "-m", "jaxrisk", "adapt", "--bundle", default_bundle_path()]
        argv += ["--recordings", *paths, "--out", os.path.join(tmp, f"B2-{run}")]
        start = time.perf_counter()
        out = subprocess.run(argv, capture_output=True, text=True, env=env)
        times.append(time.perf_counter() - start)
        if out.returncode:
            raise SystemExit(out.stderr)
    return times


def print_cli(off: float, cold: float, warm: float) -> None:
    for name, seconds, note in (
        ("jaxrisk adapt (fresh process, no cache)", off, "JAXRISK_COMPILATION_CACHE=off"),
        ("jaxrisk adapt (fresh process, cold)", cold, "empty compilation cache"),
        ("jaxrisk adapt (fresh process, warm)", warm, "the programs the cold run cached"),
    ):
        print(f"{name:39} {'':9} {'':7} {'':12} {'':11} {seconds:8.1f}  {note}")


if __name__ == "__main__":
    main()
