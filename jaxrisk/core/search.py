"""The nearest-centroid search: exact, or a shortlist per frame (``ScoreConfig.search``).

Every cell's category and, with ``likelihood="centroids"``, its likelihood curve come from
its cosines to the object LUT's ``Q`` centroids: an ``[N, c] · [c, Q]`` matmul per frame,
which at the paper's size (196 cells, 1,690 centroids of 1,024 features) is most of a
frame's cost. ``search="exact"`` (the default) computes all of them.

``search="shortlist"`` (opt-in, approximate) uses that neighbouring cells mostly show the
same object, so a few centroids are anyone's nearest. Per frame:

1. **pool**: the unit cells are summed in blocks of ``search_pool × search_pool`` cells
   (fewer rows; averaging cells of one object lowers its noise);
2. **project**: each block onto the centroids' ``search_dims`` principal directions
   (:func:`search_index`, once per program) — its approximate cosine to centroid j is
   ``(block · V) · (μⱼ · V)``, exact when the centroids span no more than those
   directions;
3. **shortlist**: each block's ``search_per_block`` nearest centroids by approximate
   cosine, together the frame's shortlist (``blocks × search_per_block`` entries; a
   centroid two blocks chose is searched once);
4. **exact**: every cell's true cosines to the shortlisted centroids only. Categories,
   the prior's top-k, the likelihood mixture and the open-set threshold τ then run on
   those columns (:func:`frame_lut` is the LUT restricted to them).

Per block rather than the frame's best few overall, so that every block's own nearest
centroid is searched (a frame-wide top-k can be filled by one large object's centroids);
on the benchmark's scenes the two were equally accurate. A cell whose nearest centroid no
block chose takes the nearest one chosen: the approximation. It needs few centroids per
category: where a category has many (a k-means over many views, each centroid its own
likelihood curve) a cell's nearest is rarely its block's, and the values drift — keep
``exact`` there. ``benchmarks/bench_cells.py`` measures both cases: the speed, the
frame-value error against exact, the rankings' agreement and how often the safest rollout
is the same.

The directions are a randomized range finder's (one power iteration, a fixed seed):
``Y = Mᵀ(M Ω)``, orthonormalised — deterministic, and close to the top singular vectors
of the centroid matrix ``M`` wherever its spectrum decays.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core.prior import ObjectLUT

SEED = 0  # of the range finder's test matrix: one set of directions per LUT


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class SearchIndex:
    """The centroids' principal directions, for ``search="shortlist"``.

    Attributes:
        directions: ``[c, d]`` orthonormal columns.
        projected: ``[Q, d]`` the centroids in those directions (``centroids @ directions``).
    """

    directions: jax.Array
    projected: jax.Array

    @property
    def dims(self) -> int:
        return int(self.directions.shape[-1])


def search_index(lut: ObjectLUT, dims: int) -> SearchIndex:
    """The ``dims`` principal directions of ``lut``'s centroids (``min(dims, c, Q)``).

    Pure (jit it, or let :class:`~jaxrisk.Scorer` compute it once per bundle); where
    ``dims`` covers every feature the directions are the identity and the shortlist's
    cosines are exact.
    """
    centroids = lut.centroids.astype(jnp.float32)
    q, c = centroids.shape
    if dims >= c:
        eye = jnp.eye(c, dtype=jnp.float32)
        return SearchIndex(eye, centroids)
    d = min(dims, q)
    omega = np.random.default_rng(SEED).normal(size=(c, d)).astype(np.float32)
    hp = jax.lax.Precision.HIGHEST
    sample = jnp.matmul(centroids.T, jnp.matmul(centroids, omega, precision=hp), precision=hp)
    directions, _ = jnp.linalg.qr(sample)  # [c, d]
    return SearchIndex(directions, jnp.matmul(centroids, directions, precision=hp))


def blocks_of(cells: jax.Array, pool: int) -> jax.Array:
    """Sums of ``pool × pool`` blocks of unit cells ``[h, w, c]`` → ``[blocks, c]`` (edge
    blocks of fewer cells where ``pool`` does not divide the grid; not re-normalised — a
    block's nearest centroids by cosine do not depend on its length)."""
    h, w, c = cells.shape
    if pool == 1:
        return cells.reshape(h * w, c)
    x = jnp.pad(cells, ((0, -h % pool), (0, -w % pool), (0, 0)))
    blocks = sum(x[i::pool, j::pool] for i in range(pool) for j in range(pool))
    return blocks.reshape(-1, c)


def shortlist(cells: jax.Array, index: SearchIndex, per_block: int, pool: int):
    """One frame's shortlist from its unit cells ``[h, w, c]``: each block's ``per_block``
    nearest centroids by approximate cosine → ``(idx, repeat)``, both ``[blocks ·
    per_block]``: the int32 centroid indices (sorted) and where an index repeats the one
    before it (to be searched once)."""
    blocks = blocks_of(cells, pool)  # [B, c]
    approx = jnp.matmul(blocks, index.directions) @ index.projected.T  # [B, Q]
    if per_block == 1:
        top = jnp.argmax(approx, axis=-1)[:, None]
    else:
        _, top = jax.lax.top_k(approx, per_block)
    idx = jnp.sort(top.reshape(-1)).astype(jnp.int32)
    repeat = jnp.concatenate([jnp.zeros(1, bool), idx[1:] == idx[:-1]])
    return idx, repeat


def frame_lut(lut: ObjectLUT, idx: jax.Array) -> ObjectLUT:
    """``lut`` restricted to the centroids ``idx`` (the same categories and names)."""
    return ObjectLUT(lut.centroids[idx], lut.category[idx], lut.names)
