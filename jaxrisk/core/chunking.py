"""Fixed-size chunks over a leading axis, so memory does not grow with the batch."""

from collections.abc import Callable

import jax
from jax import lax


def chunked(f: Callable, xs, size: int):
    """``f`` over ``xs`` (a pytree, leading axis N) in chunks of ``size`` rows.

    ``f`` maps a chunk ``[size, ...]`` to outputs with the same leading axis. The size is
    evened out to ``⌈N / ⌈N / size⌉⌉`` (1,792 rows in chunks of 1,024 are two of 896, not
    1,024 + an overlapping 1,024). Chunks are sliced in place inside a loop (no padded copy
    of the inputs); a last chunk that would run past N starts at ``N − size`` and overlaps
    its predecessor, rewriting rows with identical values. One chunk shape, one compiled
    body, whatever N is.
    """
    n = jax.tree_util.tree_leaves(xs)[0].shape[0]
    if n == 0:
        return f(xs)  # nothing to chunk
    size = max(1, min(size, n))
    count = -(-n // size)
    size = -(-n // count)
    if size == n:
        return f(xs)

    def take(start):
        return jax.tree_util.tree_map(lambda x: lax.dynamic_slice_in_dim(x, start, size), xs)

    shapes = jax.eval_shape(lambda: f(take(0)))
    out = jax.tree_util.tree_map(lambda s: jax.numpy.zeros((n, *s.shape[1:]), s.dtype), shapes)

    def body(i, out):
        start = lax.min(i * size, n - size)
        ys = f(take(start))
        return jax.tree_util.tree_map(
            lambda o, y: lax.dynamic_update_slice_in_dim(o, y, start, 0), out, ys
        )

    return lax.fori_loop(0, count, body, out)
