"""The exact weighted selection: bisection against two alternatives, A/B in one process.

``jaxrisk.core.values._select`` bisects 32-bit order keys (~24 counting passes). This
times it, under ``jax.vmap`` as a map query uses it, against

- ``pivots``: ``p`` pivots per pass (log₂(p + 1) bits of the bracket per pass, p counts);
- ``stride``: a bracket from a sorted strided subsample (every s-th entry; ranks
  r ± a·√r + 2 around the target), checked by two counting passes (fallback: the full
  range), then the same bisection inside it;

on the shape of one map-query chunk (1,190 queries × 1,760 map points, integer weights,
5 % unused), alternating the variants each round. Every variant's answer is checked equal
to the bisection's. Prints a table (ms per chunk: median and minimum).

    python benchmarks/ab_selection.py --rounds 15
"""

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np
from bench_core import cpu_name

from jaxrisk.core.values import _order_key, _select

_MAX = jnp.iinfo(jnp.int32).max
_MIN = jnp.iinfo(jnp.int32).min


def _bracket(keys: jax.Array, w: jax.Array) -> tuple[jax.Array, jax.Array]:
    used = w > 0
    return jnp.min(jnp.where(used, keys, _MAX)), jnp.max(jnp.where(used, keys, _MIN))


def _bisect(keys: jax.Array, w: jax.Array, k: jax.Array, lo: jax.Array, hi: jax.Array):
    def step(bounds):
        lo, hi = bounds
        mid = lo + ((hi.astype(jnp.uint32) - lo.astype(jnp.uint32)) >> 1).astype(jnp.int32)
        enough = jnp.sum(jnp.where(keys <= mid, w, 0.0)) > k
        return jnp.where(enough, lo, mid + 1), jnp.where(enough, mid, hi)

    return jax.lax.while_loop(lambda b: b[0] < b[1], step, (lo, jnp.maximum(lo, hi)))[0]


def select_pivots(keys: jax.Array, w: jax.Array, k: jax.Array, p: int = 3) -> jax.Array:
    """``p`` evenly spaced pivots per pass; the bracket shrinks to one of p + 1 parts."""
    lo, hi = _bracket(keys, w)
    part = jnp.arange(1, p + 1, dtype=jnp.uint32)

    def step(bounds):
        lo, hi = bounds
        span = hi.astype(jnp.uint32) - lo.astype(jnp.uint32)
        offset = span // (p + 1) * part + (span % (p + 1)) * part // (p + 1)
        pivot = lo + offset.astype(jnp.int32)
        count = jnp.sum(jnp.where(keys[:, None] <= pivot[None, :], w[:, None], 0.0), axis=0)
        enough = count > k
        first = jnp.argmax(enough)
        below = jnp.where(first > 0, pivot[jnp.maximum(first - 1, 0)] + 1, lo)
        found = jnp.any(enough)
        return jnp.where(found, below, pivot[p - 1] + 1), jnp.where(found, pivot[first], hi)

    return jax.lax.while_loop(lambda b: b[0] < b[1], step, (lo, jnp.maximum(lo, hi)))[0]


def select_stride(
    keys: jax.Array, w: jax.Array, k: jax.Array, stride: int = 16, spread: float = 3.0
) -> jax.Array:
    """Bisection inside a bracket read off a sorted strided subsample (checked by counts)."""
    used = w > 0
    sub = jnp.sort(jnp.where(used, keys, _MAX)[::stride])
    n = sub.shape[0]
    rank = k * jnp.sum(w[::stride]) / jnp.maximum(jnp.sum(w), 1.0)
    margin = spread * jnp.sqrt(jnp.maximum(rank, 1.0)) + 2.0
    i_lo = jnp.clip(jnp.floor(rank - margin), 0, n - 1).astype(jnp.int32)
    i_hi = jnp.clip(jnp.ceil(rank + margin), 0, n - 1).astype(jnp.int32)
    b_lo, b_hi = sub[i_lo], sub[i_hi]
    lo, hi = _bracket(keys, w)
    lo_ok = (jnp.sum(jnp.where(keys < b_lo, w, 0.0)) <= k) & (i_lo > 0)
    hi_ok = (jnp.sum(jnp.where(keys <= b_hi, w, 0.0)) > k) & (b_hi < _MAX)
    return _bisect(keys, w, k, jnp.where(lo_ok, b_lo, lo), jnp.where(hi_ok, b_hi, hi))


def main() -> None:
    """Run the A/B and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--queries", type=int, default=1190)
    parser.add_argument("--points", type=int, default=1760)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    shape = (args.queries, args.points)
    x = jnp.asarray(0.3 + 0.7 * rng.random(shape) ** 2, jnp.float32)
    w = jnp.asarray(rng.integers(1, 300, shape) * (rng.random(shape) > 0.05), jnp.float32)
    k = jnp.floor(0.75 * (jnp.sum(w, axis=1) - 1.0))
    keys = jax.vmap(_order_key)(x)
    variants = {
        "bisection (in use)": _select,
        "pivots, p = 3": select_pivots,
        "stride 16, ±3√r": select_stride,
        "stride 8, ±3√r": lambda a, b, c: select_stride(a, b, c, 8),
        "stride 16, ±2√r": lambda a, b, c: select_stride(a, b, c, 16, 2.0),
    }
    fns = {name: jax.jit(jax.vmap(f)) for name, f in variants.items()}
    reference = None
    equal = {}
    for name, fn in fns.items():
        out = np.asarray(fn(keys, w, k))
        reference = out if reference is None else reference
        equal[name] = bool(np.array_equal(out, reference))
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(args.rounds):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn(keys, w, k).block_until_ready()
            times[name].append(time.perf_counter() - start)
    print(f"# {cpu_name()}, jax {jax.__version__}, float32")
    print(f"# {args.queries} queries × {args.points} points, q = 0.75, {args.rounds} rounds")
    print("| variant | median ms | min ms | vs bisection | equal |")
    print("|---|---|---|---|---|")
    base = np.median(times["bisection (in use)"])
    for name, ts in times.items():
        med = np.median(ts)
        ratio = med / base
        print(f"| {name} | {1e3 * med:.2f} | {1e3 * min(ts):.2f} | {ratio:.2f}× | {equal[name]} |")


if __name__ == "__main__":
    main()
