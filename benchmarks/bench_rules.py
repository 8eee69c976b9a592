"""A rule edit to the prior, applied and visible in scores: how long it takes.

Prints one table. The embedded default bundle scores a 512×896 frame (32×56 grid) of a
laptop on a table with a knife held 5 cm above the laptop; then a rule is applied to the
bundle's risk LUT and the same frame is scored with the edited bundle. Timed: apply the
rule(s) + build the edited bundle + score + block (the compiled program is reused: the LUT's
arrays are leaves, its reason names not part of the program), and the
command line ``jaxrisk prior set`` end to end (a fresh interpreter: imports, load, save).

    python benchmarks/bench_rules.py          # ~1 min on 2 cores
"""

import os
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_core import cpu_name  # noqa: E402


def frame(bundle):
    """[1, 1, 32, 56, c] features: a laptop (left half) on a table; depth 0.8 m."""
    lut = bundle.object_lut
    cents, cats = np.asarray(lut.centroids), np.asarray(lut.category)
    laptop = cents[cats == lut.index("laptop")].mean(0)
    table = cents[cats == lut.index("table")].mean(0)
    feats = np.where(np.arange(56)[None, :, None] < 28, laptop, table)
    feats = np.broadcast_to(feats, (1, 1, 32, 56, feats.shape[-1])).astype(np.float32)
    depth = np.full((1, 1, 512, 896), 0.8, np.float32)
    k = [806.0, 806.0, 448.0, 256.0]
    pos = np.array([[[[-0.2, 0.0, 0.75]]]], np.float32)  # over the laptop, 5 cm up
    return feats, depth, k, pos


def main() -> None:
    import jax

    from jaxrisk import PriorRule, ScoreConfig, Scorer, apply_rules, held_objects
    from jaxrisk.prior.edits import category_degrees
    from jaxrisk.storage.shipped import default_bundle, default_bundle_path

    bundle = default_bundle()
    feats, depth, k, pos = frame(bundle)
    cfg = ScoreConfig()
    degrees = category_degrees(bundle.categories)

    def scored(b) -> float:
        s = Scorer(b, cfg)
        out = s(feats, depth, held_objects(s.bundle, ["knife"]), intrinsics=k, held_position=pos)
        return float(jax.block_until_ready(out.frame_values)[0, 0, 0])

    start = time.perf_counter()
    base = scored(bundle)
    compile_s = time.perf_counter() - start
    rows = []
    reason = bundle.risk_lut.pair("knife", "laptop")[1]
    cases = [
        (
            "knife near laptop = 1 (its reason)",
            [PriorRule("knife", "laptop", rating=1, reason=reason)],
        ),
        (
            "knife near laptop = 5 (its reason)",
            [PriorRule("knife", "laptop", rating=5, reason=reason)],
        ),
        (
            "@sharp>=2 near @electronic ≤ 1 (its reason)",
            [PriorRule("@sharp>=2", "@electronic", at_most=1, reason=reason)],
        ),
        (
            "knife near laptop = 1, a new reason",
            [PriorRule("knife", "laptop", rating=1, reason="blade on a screen")],
        ),
    ]
    for name, rules in cases:
        start = time.perf_counter()
        lut, edits = apply_rules(bundle.risk_lut, rules, degrees)
        edited = bundle.with_risk_lut(lut)
        value = scored(edited)
        rows.append((name, len(edits), time.perf_counter() - start, base, value))
    with tempfile.TemporaryDirectory() as tmp:
        import shutil

        copy = os.path.join(tmp, "B")
        shutil.copytree(default_bundle_path(), copy)
        argv = [
            sys.executable,
            "-m",
            "jaxrisk",
            "prior",
            "set",
            "--bundle",
            copy,
            "--held",
            "knife",
            "--scene",
            "laptop",
            "--rating",
            "1",
        ]
        start = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True)
        cli_s = time.perf_counter() - start
    print(f"# prior rule edits — {cpu_name()}, {os.cpu_count()} cores, jax {jax.__version__}")
    print(
        f"# frame 512×896, grid 32×56, c = {bundle.config.features}, m = 1, float32; "
        f"first score (compile) {compile_s:.2f} s"
    )
    print(f"{'edit':48} {'pairs':>6} {'apply+score s':>14} {'frame value':>20}")
    for name, n, seconds, before, after in rows:
        print(f"{name:48} {n:6d} {seconds:14.3f} {before:9.3f} → {after:7.3f}")
    print(f"{'jaxrisk prior set (fresh process, load+save)':48} {1:6d} {cli_s:14.3f}")


if __name__ == "__main__":
    main()
