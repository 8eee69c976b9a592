"""The per-pixel stage alone: grid fields → pixels → posterior → frame value, per frame.

Cell fields of a 32 × 56 grid (random increasing control values, n = 10; random priors)
for m held objects, upsampled to 512 × 896 pixels, the euclidean posterior on a random
depth image and the frame statistic (the paper's 0.75 quantile), run exactly as the
scorer's frame loop runs it (``chunked`` one frame at a time, ``_one_frame``), in values
and images modes; the network is not in it. ``--ab OTHER`` runs the same on another
checkout in alternating child processes (the host drifts more than a change's effect) and
prints both with their ratio.

    python benchmarks/bench_pixels.py
    git worktree add /tmp/base <commit> && python benchmarks/bench_pixels.py --ab /tmp/base
"""

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
H, W, h, w, n, F = 512, 896, 32, 56, 10, 2
CASES = [(1, "values"), (1, "images"), (6, "values"), (6, "images")]


def stage_times(root: str, repeats: int) -> dict:
    """ms per (frame, held object) of each case, for the checkout at ``root``."""
    sys.path.insert(0, root)
    import functools

    import jax
    import jax.numpy as jnp

    import jaxrisk.core.score as S
    import jaxrisk.core.stages as ST
    from jaxrisk.core.chunking import chunked
    from jaxrisk.core.config import ScoreConfig

    assert S.__file__.startswith(os.path.abspath(root)), S.__file__
    up = lambda f: ST.planes_to_pixels(ST.planes_of(f), H, W)  # noqa: E731
    rng = np.random.default_rng(0)
    out = {}
    for m, outputs in CASES:
        z = np.cumsum(np.exp(rng.normal(size=(F, h, w, m, n))), -1)
        cells = ST.Fields(
            jnp.asarray(z / (1 + z[..., -1:]), jnp.float32),
            jnp.asarray(rng.uniform(0.2, 1, (F, h, w, m)), jnp.float32),
            jnp.zeros((F, h, w, m), jnp.int32),
            jnp.zeros((F, h, w), jnp.int32),
        )
        frames = dict(
            cells=cells,
            depth=jnp.asarray(rng.uniform(0.3, 2.0, (F, H, W)), jnp.float32),
            k=jnp.tile(jnp.asarray([[600.0, 600.0, W / 2, H / 2]]), (F, 1)),
            pos=jnp.asarray(rng.normal(size=(F, m, 3)) * 0.2 + [0, 0, 0.8], jnp.float32),
            valid=jnp.ones((F, H, W), bool),
        )
        frame = functools.partial(
            S._one_frame, max_distance=0.5, config=ScoreConfig(outputs=outputs)
        )

        def one(x, frame=frame):
            f = jax.tree.map(lambda a: a[None], up(jax.tree.map(lambda a: a[0], x["cells"])))
            return jax.vmap(frame)(f, x["depth"], x["k"], x["pos"], x["valid"])

        run = jax.jit(lambda x, one=one: chunked(one, x, 1))
        jax.block_until_ready(run(frames))
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            jax.block_until_ready(run(frames))
            times.append(time.perf_counter() - start)
        out[f"m={m} {outputs}"] = float(np.median(times)) / F / m * 1e3
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ab", metavar="OTHER_CHECKOUT", help="compare with another checkout")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(stage_times(args.child, args.repeats)))
        return
    here = os.path.dirname(HERE)
    roots = [os.path.abspath(args.ab), here] if args.ab else [here]
    runs: dict[str, list[dict]] = {r: [] for r in roots}
    for _ in range(args.rounds if args.ab else 1):
        for root in roots:
            cmd = [sys.executable, __file__, "--child", root, "--repeats", str(args.repeats)]
            env = dict(os.environ, JAX_PLATFORMS="cpu")
            done = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
            runs[root].append(json.loads(done.stdout.strip().splitlines()[-1]))
    print(f"per-pixel stage, {H} × {W} pixels from a {h} × {w} grid, n = {n}, float32; "
          f"ms per (frame, held object), median of {args.repeats} (× rounds)\n")  # fmt: skip
    header = " | ".join(os.path.basename(r) or r for r in roots)
    print(f"| case | {header} |" + (" A / B |" if args.ab else ""))
    print("|---|" + "---|" * len(roots) + ("---|" if args.ab else ""))
    for m, outputs in CASES:
        key = f"m={m} {outputs}"
        cells = [float(np.median([r[key] for r in runs[root]])) for root in roots]
        ratio = f" {cells[0] / cells[1]:.2f}× |" if args.ab else ""
        print(f"| {key} | " + " | ".join(f"{c:.1f}" for c in cells) + " |" + ratio)


if __name__ == "__main__":
    main()
