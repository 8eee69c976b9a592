"""Map and costmap queries called as they come (outside a jit), from NumPy and from torch.

The demo's table scene (192 × 256 frame, cell map, the embedded default bundle, the
demo's P99, m = 1), its costmap at 4 cm; 256 candidate rollouts × 12 steps, float32.
Per query: op by op (``jax.disable_jit()``: every operation dispatched from Python, an
upper bound of an uncompiled call), the library's call as it is now (its own compiled
program), the same inside a user's ``jax.jit``, and ``jaxrisk.torch`` on torch tensors
(DLPack; results as tensors). Compilation is timed apart (first call − warm call).

    python benchmarks/bench_query_calls.py           # ~1 min on 2 cores
    python benchmarks/bench_query_calls.py --quick   # small shapes, a smoke run
"""

import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_core import cpu_name, quick_args  # noqa: E402
from bench_costmap import demo_map  # noqa: E402
from bench_map import timed  # noqa: E402


def main():
    import jax

    import jaxrisk

    args = quick_args(__doc__)
    rmap, start, goal = demo_map()
    cmap = jaxrisk.build_costmap(rmap, resolution=0.04)
    n, t = (16, 4) if args.quick else (256, 12)
    rng = np.random.default_rng(0)
    line = np.linspace(start, goal, t)
    paths = (line[None] + rng.normal(0.0, 0.05, (n, t, 3)) * [1, 1, 0]).astype(np.float32)
    paths = paths[:, :, None]  # [N, T, m = 1, 3]
    try:
        import torch

        import jaxrisk.torch as jt
    except ImportError:
        torch = jt = None
    print(f"# {cpu_name()}; {n} rollouts × {t} steps, m = 1, float32; seconds per call")
    print("| query | way | compile (s) | call (s) |")
    print("|---|---|---:|---:|")
    for name, target, query in (
        ("map_trajectory_values", rmap, jaxrisk.map_trajectory_values),
        ("costmap_trajectory_values", cmap, jaxrisk.costmap_trajectory_values),
    ):
        user_jit = jax.jit(query)

        def op_by_op(q=query, m=target):
            with jax.disable_jit():
                return jax.block_until_ready(q(m, paths).trajectory_values)

        ways = [
            ("op by op (jax.disable_jit)", op_by_op),
            ("library call", lambda q=query, m=target: jax.block_until_ready(q(m, paths))),
            (
                "inside a user's jit",
                lambda j=user_jit, m=target: jax.block_until_ready(j(m, paths)),
            ),
        ]
        if jt is not None:
            tensors = torch.from_numpy(paths)
            wrapped = getattr(jt, name)
            ways.append(
                ("jaxrisk.torch", lambda w=wrapped, m=target, x=tensors: w(m, x).trajectory_values)
            )
        for way, fn in ways:
            compile_s, call_s = timed(fn, 1 if way.startswith("op") else args.repeats)
            print(f"| {name} | {way} | {compile_s:.2f} | {call_s:.4f} |")


if __name__ == "__main__":
    main()
