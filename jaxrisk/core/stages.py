"""The scene fields a frame's posterior needs, stage by stage.

- :func:`cell_fields`: likelihood control values and prior of unit feature cells, for
  every held object (the network and the two LUTs);
- :func:`grid_to_pixels`: fields on the feature grid → per pixel (control values and prior
  bilinearly, category and reason ids from the cell under the pixel centre);
- :func:`pixel_fields`: the original's way instead — features bilinearly interpolated to
  every pixel, re-normalised to unit length, then :func:`cell_fields` at each pixel;
- :func:`frame_fields`: either of the two for frames ``[F, h, w, c]``, by configuration;
  with ``planes=True`` the same numbers in the scorer's layout (a plane per held object
  and control value, upsampled by two small matmuls).

Bilinear upsampling of control values keeps every pixel's curve a valid CDF (a convex
combination of increasing control vectors is increasing), but interpolates the network's
outputs rather than evaluating the network on interpolated features; the benchmark
measures that difference.

**The centroid likelihood**: the network once per (held object, LUT centroid) pair.

For world-model planners whose rollouts are predicted feature frames, the scene changes
per rollout and no map can be built once; the network pass per cell then dominates. The
object LUT already tells which centroids a cell is near, so (opt-in,
``ScoreConfig(likelihood="centroids")``) the likelihood is taken from the curves of those
centroids instead, evaluated once per program:

    ctrl(held, φ) ≈ Σ_{j ∈ top-k(φ)} w_j · ctrl(held, μ_j),  w = softmax(temperature · cos(φ, μ_j))

with k = ``likelihood_top_k`` (1: the nearest centroid's curve) and the temperature
``likelihood_temperature``. A frame then costs the cosine matmul the prior needs anyway. A convex
combination of increasing control vectors is increasing, so every curve stays a CDF. The
network stays the default; ``benchmarks/bench_plan.py`` measures the error.

**Grid → pixel resampling** (half-pixel centres, as ``align_corners=False``).

Grid cell i of an ``h``-cell axis covers pixels [i·H/h, (i+1)·H/h); pixel Y samples the
grid at s = (Y + 0.5)·h/H − 0.5, clamped to [0, h − 1], which is what PyTorch's
``interpolate(mode="bilinear", align_corners=False)`` and ``jax.image.resize`` do when
upsampling. Discrete ids take the cell under the pixel *centre*, floor((Y + 0.5)·h/H)
(PyTorch's ``nearest-exact``), the cell with the larger bilinear weight. Weights and
indices are NumPy constants: one program per shape.
"""

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.chunking import chunked
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.geometry import unit
from jaxrisk.core.inference import RiskFieldWeights
from jaxrisk.core.inputs import HeldObjects
from jaxrisk.core.prior import ObjectLUT, classify, prior
from jaxrisk.core.search import SearchIndex, frame_lut, search_index, shortlist


def bilinear_taps(out: int, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lower index, upper index, upper weight) of each of ``out`` samples of a ``size`` axis."""
    src = np.clip((np.arange(out) + 0.5) * size / out - 0.5, 0.0, size - 1)
    lo = np.floor(src).astype(np.int32)
    hi = np.minimum(lo + 1, size - 1).astype(np.int32)
    return lo, hi, (src - lo).astype(np.float32)


def nearest_index(out: int, size: int) -> np.ndarray:
    """Grid cell under the centre of each of ``out`` pixels: floor((Y + 0.5)·size/out)."""
    return np.minimum(((2 * np.arange(out) + 1) * size) // (2 * out), size - 1).astype(np.int32)


def _lerp_axis(x: jax.Array, axis: int, out: int) -> jax.Array:
    lo, hi, w = bilinear_taps(out, x.shape[axis])
    shape = [1] * x.ndim
    shape[axis] = out
    w = w.reshape(shape)
    return jnp.take(x, lo, axis=axis) * (1.0 - w) + jnp.take(x, hi, axis=axis) * w


def bilinear(x: jax.Array, height: int, width: int) -> jax.Array:
    """Bilinear upsampling ``x[h, w, ...] -> [H, W, ...]`` (separable: rows, then columns)."""
    return _lerp_axis(_lerp_axis(x, 0, height), 1, width)


def interpolation_matrix(out: int, size: int) -> np.ndarray:
    """``[out, size]`` bilinear weights: row Y holds the two taps of sample Y (half-pixel
    centres, clamped), so ``matrix @ x`` resamples axis 0 of ``x`` as :func:`bilinear` does."""
    lo, hi, w = bilinear_taps(out, size)
    matrix = np.zeros((out, size), np.float32)
    rows = np.arange(out)
    np.add.at(matrix, (rows, lo), 1.0 - w)
    np.add.at(matrix, (rows, hi), w)
    return matrix


def bilinear_planes(x: jax.Array, height: int, width: int) -> jax.Array:
    """Bilinear upsampling of planes ``x[..., h, w] -> [..., H, W]`` as two small matmuls.

    The same samples as :func:`bilinear` (each output sums two taps per axis; the other
    weights are exact zeros), but the output is a matmul's, materialised once: XLA on CPU
    fuses a gather-based upsampling into every consumer, recomputing it per consumer (a
    frame's quantile passes read it ~10 times), which made the per-pixel stage ~20× slower.
    """
    x = x.astype(jnp.float32)
    wy = jnp.asarray(interpolation_matrix(height, x.shape[-2]))
    rows = jnp.einsum("Yh,...hw->...Yw", wy, x, precision="highest")
    wx = jnp.asarray(interpolation_matrix(width, x.shape[-1]))
    # A dense [w, W] product, though only 2 of each output's w weights are nonzero. Tried
    # and measured slower: a banded form (3 taps per block of output columns, ~20× fewer
    # flops) and columns first (fewer flops at 32 × 56): XLA turns them into fusions that
    # it recomputes in every consumer, 3× slower overall.
    return jnp.einsum("...Yw,Xw->...YX", rows, wx, precision="highest")


def nearest(x: jax.Array, height: int, width: int) -> jax.Array:
    """Cell-under-centre upsampling ``x[h, w, ...] -> [H, W, ...]`` (category and reason ids)."""
    rows = jnp.take(x, nearest_index(height, x.shape[0]), axis=0)
    return jnp.take(rows, nearest_index(width, x.shape[1]), axis=1)


def bilinear_at(
    grid: jax.Array, rows: jax.Array, cols: jax.Array, height: int, width: int
) -> jax.Array:
    """``bilinear(grid, height, width)[rows, cols]`` without materialising the full image.

    Args:
        grid: ``[h, w, ...]``.
        rows, cols: ``[B]`` int pixel coordinates in the ``height × width`` image.

    Returns:
        ``[B, ...]`` samples.
    """
    ylo, yhi, wy = (jnp.asarray(a)[rows] for a in bilinear_taps(height, grid.shape[0]))
    xlo, xhi, wx = (jnp.asarray(a)[cols] for a in bilinear_taps(width, grid.shape[1]))
    extra = (1,) * (grid.ndim - 2)
    wy, wx = wy.reshape(-1, *extra), wx.reshape(-1, *extra)
    top = grid[ylo, xlo] * (1.0 - wx) + grid[ylo, xhi] * wx
    bottom = grid[yhi, xlo] * (1.0 - wx) + grid[yhi, xhi] * wx
    return top * (1.0 - wy) + bottom * wy


def centroid_curves(
    bundle: ModelBundle,
    held: HeldObjects,
    config: ScoreConfig = ScoreConfig(),
    weights: RiskFieldWeights | None = None,
) -> jax.Array:
    """The network's control values for every held object × LUT centroid: ``[m, Q, n]``."""
    return bundle.model.cross(
        held.features,
        bundle.object_lut.centroids,
        matmul_dtype=config.matmul_dtype,
        weights=weights,
    )


def network_constants(
    bundle: ModelBundle, held: HeldObjects, config: ScoreConfig, weights
) -> jax.Array | None:
    """The centroid curves when ``config`` asks for them (once per program), else None."""
    if config.likelihood != "centroids":
        return None
    return centroid_curves(bundle, held, config, weights)


def mixture_likelihood(
    curves: jax.Array, cos: jax.Array, top_k: int, temperature: float
) -> jax.Array:
    """Control values ``[m, N, n]`` of cells with cosines ``cos[N, Q]`` to the centroids.

    Args:
        curves: :func:`centroid_curves` ``[m, Q, n]``.
        cos: ``[N, Q]`` cosine of each cell to each centroid.
        top_k: centroids mixed per cell (1: the nearest one's curve).
        temperature: softmax temperature of the mixture weights.
    """
    k = min(top_k, cos.shape[-1])
    if k == 1:
        return curves[:, jnp.argmax(cos, axis=-1)]
    top_cos, top_idx = jax.lax.top_k(cos, k)  # [N, k]
    weights = jax.nn.softmax(temperature * top_cos, axis=-1)
    return jnp.einsum("nk,mnkc->mnc", weights, curves[:, top_idx])


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Fields:
    """Scene fields on cells or pixels ``[...]`` for ``m`` held objects.

    Attributes:
        ctrl: ``[..., m, n]`` likelihood control values.
        prior: ``[..., m]`` P(safe) h.
        reason: ``[..., m]`` int32 hazard-reason id (−1 none).
        category: ``[...]`` int32 scene category (−1 unknown).
        spread: ``[..., m]`` an ensemble's disagreement: the std over its members of the
            control values, averaged over the n controls (None: one network).
        other: ``[..., m, n]`` with an ensemble and ``outputs="images"``: the control values
            of the estimate not scored — the upper bound when ``ctrl`` is the mean, the mean
            when it is the bound — for the second risk image (None otherwise).
    """

    ctrl: jax.Array
    prior: jax.Array
    reason: jax.Array
    category: jax.Array
    spread: jax.Array | None = None
    other: jax.Array | None = None


def likelihood_weights(bundle: ModelBundle, config: ScoreConfig):
    """The network's inference weights, prepared once per program; for ``config.risk``
    ``mean``/``upper`` every ensemble member's, stacked on a leading member axis.

    Raises:
        ValueError: ``mean``/``upper`` for a bundle without an ensemble.
    """
    if config.risk == "single":
        return bundle.model.inference_weights(config.matmul_dtype)
    members = bundle.members
    if members is None:
        raise ValueError(
            f"ScoreConfig.risk={config.risk!r} needs an ensemble bundle (jaxrisk train "
            "--ensemble K); this bundle has one network: use risk='single'"
        )
    prepare = lambda p: nnx.merge(members.graphdef, p).inference_weights(config.matmul_dtype)  # noqa: E731
    return jax.vmap(prepare)(members.params)


def ensemble_estimates(ctrl: jax.Array, kappa: float) -> tuple[jax.Array, jax.Array]:
    """``[K, ..., n]`` members' control values → ``(mean, upper)`` ``[..., n]``: the mean,
    and the mean less ``kappa`` standard deviations clipped to [0, 1], non-decreasing."""
    mean = jnp.mean(ctrl, axis=0)
    low = jnp.clip(mean - kappa * jnp.std(ctrl, axis=0), 0.0, 1.0)
    return mean, jax.lax.cummax(low, axis=low.ndim - 1)


def cell_fields(
    bundle: ModelBundle,
    held: HeldObjects,
    cells: jax.Array,
    config: ScoreConfig = ScoreConfig(),
    weights: RiskFieldWeights | None = None,
    curves: jax.Array | None = None,
    lut: ObjectLUT | None = None,
    repeat: jax.Array | None = None,
) -> Fields:
    """Likelihood and prior of unit feature cells ``cells[N, c]`` → :class:`Fields` ``[N]``.

    ``weights`` passes :meth:`RiskField.inference_weights` and ``curves`` the
    :func:`~jaxrisk.core.stages.centroid_curves` (``likelihood="centroids"``)
    precomputed: the scorer computes them once per program rather than once per chunk.
    ``lut`` searches these centroids instead of the bundle's (a frame's shortlist,
    :func:`~jaxrisk.core.search.frame_lut`, with ``curves`` restricted to them), leaving
    out those where ``repeat [Q]`` is true (a centroid listed twice).
    """
    lut = bundle.object_lut if lut is None else lut
    cos = cells @ lut.centroids.T  # [N, Q]
    if repeat is not None:  # never a cell's nearest, no weight in any top-k
        cos = jnp.where(repeat, -jnp.inf, cos)
    if config.likelihood == "centroids":
        if curves is None:
            curves = centroid_curves(bundle, held, config, weights)
        ctrl = mixture_likelihood(
            curves, cos, config.likelihood_top_k, config.likelihood_temperature
        )  # [m, N, n]
    else:
        if weights is None:
            weights = likelihood_weights(bundle, config)
        cross = functools.partial(
            bundle.model.cross, held.features, cells, matmul_dtype=config.matmul_dtype
        )
        if config.risk == "single":
            ctrl = cross(weights=weights)  # [m, N, n]
        else:  # every member on the same cells: [K, m, N, n] → the two estimates
            each = jax.vmap(lambda w: cross(weights=w))(weights)
            mean, upper = ensemble_estimates(each, config.kappa)
            ctrl, other = (mean, upper) if config.risk == "mean" else (upper, mean)
            spread = jnp.mean(jnp.std(each, axis=0), -1).T
            other = jnp.moveaxis(other, 0, 1) if config.outputs == "images" else None
    classes = classify(cells, lut, config.prior, cos)
    h, reason = jax.vmap(lambda c: prior(c, classes, bundle.risk_lut))(held.category)
    if config.likelihood != "network" or config.risk == "single":
        spread = other = None
    return Fields(jnp.moveaxis(ctrl, 0, 1), h.T, reason.T, classes.category, spread, other)


def grid_to_pixels(fields: Fields, height: int, width: int) -> Fields:
    """:class:`Fields` on an ``h × w`` grid → on ``height × width`` pixels (half-pixel centres)."""
    up = lambda x: None if x is None else bilinear(x, height, width)  # noqa: E731
    return Fields(
        up(fields.ctrl),
        up(fields.prior),
        nearest(fields.reason, height, width),
        nearest(fields.category, height, width),
        up(fields.spread),
        up(fields.other),
    )


def pixel_fields(
    bundle: ModelBundle,
    held: HeldObjects,
    grids: jax.Array,
    height: int,
    width: int,
    config: ScoreConfig = ScoreConfig(),
    weights: RiskFieldWeights | None = None,
    curves: jax.Array | None = None,
) -> Fields:
    """Network and prior at every pixel of frames ``grids[F, h, w, c]`` → ``Fields [F, H, W]``.

    Each pixel's feature is the bilinear interpolation of the grid (half-pixel centres)
    re-normalised to unit length; pixels go through the network :func:`cells_per_call` at
    a time (``pairs_per_chunk`` held-pixel pairs), so the interpolated features never exist
    for the whole frame at once.
    """
    grids = jnp.asarray(grids, jnp.float32)
    frames = grids.shape[0]
    idx = jnp.arange(frames * height * width)
    frame, rest = jnp.divmod(idx, height * width)
    rows, cols = jnp.divmod(rest, width)

    def at_pixels(ids):
        f, r, c = ids
        sample = jax.vmap(lambda i, y, x: bilinear_at(grids[i], y[None], x[None], height, width)[0])
        return cell_fields(bundle, held, unit(sample(f, r, c)), config, weights, curves)

    out = chunked(at_pixels, (frame, rows, cols), cells_per_call(config, held))
    return jax.tree_util.tree_map(lambda x: x.reshape(frames, height, width, *x.shape[1:]), out)


def cells_per_call(config: ScoreConfig, held: HeldObjects) -> int:
    """Cells per network call: ``pairs_per_chunk`` (held, cell) pairs over the m held objects."""
    return max(1, config.pairs_per_chunk // held.features.shape[0])


def grid_cells(
    bundle: ModelBundle,
    held: HeldObjects,
    grids: jax.Array,
    config: ScoreConfig = ScoreConfig(),
    weights: RiskFieldWeights | None = None,
    curves: jax.Array | None = None,
    index: SearchIndex | None = None,
) -> Fields:
    """:func:`cell_fields` of every cell of frames ``grids[F, h, w, c]`` → ``Fields [F, h, w]``
    (all frames' cells together, :func:`cells_per_call` at a time).

    With ``search="shortlist"`` each frame searches its own shortlist of centroids
    (:mod:`jaxrisk.core.search`; ``index`` passes :func:`~jaxrisk.core.search.search_index`
    precomputed), whole frames at a time."""
    frames, h, w, c = grids.shape
    cells = unit(grids.reshape(-1, c).astype(jnp.float32))  # [F*h*w, c]
    lut = bundle.object_lut
    q = lut.centroids.shape[0]
    pool = config.search_pool
    size = -(-h // pool) * -(-w // pool) * config.search_per_block  # the shortlist's length
    if config.search == "exact" or size >= q:
        out = chunked(
            lambda x: cell_fields(bundle, held, x, config, weights, curves),
            cells,
            cells_per_call(config, held),
        )
        return jax.tree_util.tree_map(lambda x: x.reshape(frames, h, w, *x.shape[1:]), out)
    mixed = config.likelihood_top_k if config.likelihood == "centroids" else 1
    mixed = max(mixed, config.prior.top_k if config.prior.mode != "top1" else 1)
    if size < mixed:
        raise ValueError(
            f"ScoreConfig(search='shortlist') lists {size} centroids per frame of {h} × {w} "
            f"cells (blocks of {pool} × {pool}, search_per_block={config.search_per_block}), "
            f"fewer than the {mixed} a cell mixes: raise search_per_block or lower the top-k"
        )
    if config.likelihood == "centroids" and curves is None:
        curves = centroid_curves(bundle, held, config, weights)
    index = search_index(lut, config.search_dims) if index is None else index

    def frame(x):  # one frame's unit cells [h, w, c]
        idx, repeat = shortlist(x, index, config.search_per_block, pool)
        mine = None if curves is None else curves[:, idx]
        cells = x.reshape(h * w, c)
        return cell_fields(bundle, held, cells, config, weights, mine, frame_lut(lut, idx), repeat)

    per_call = max(1, cells_per_call(config, held) // (h * w))
    out = chunked(jax.vmap(frame), cells.reshape(frames, h, w, c), per_call)
    return jax.tree_util.tree_map(lambda x: x.reshape(frames, h, w, *x.shape[2:]), out)


def frame_fields(
    bundle: ModelBundle,
    held: HeldObjects,
    grids: jax.Array,
    height: int,
    width: int,
    config: ScoreConfig = ScoreConfig(),
    weights: RiskFieldWeights | None = None,
    curves: jax.Array | None = None,
    *,
    planes: bool = False,
    index: SearchIndex | None = None,
) -> Fields:
    """Per-pixel :class:`Fields` ``[F, H, W]`` of frames ``grids[F, h, w, c]``.

    ``resolution="grid"``: :func:`grid_cells`, then :func:`grid_to_pixels`; ``"pixel"``:
    :func:`pixel_fields`. ``planes=True`` gives the same numbers in the scorer's layout:
    ``ctrl [F, m, n, H, W]``, ``prior``/``reason [F, m, H, W]``, ``category [F, H, W]``
    (on the grid path upsampled by :func:`planes_to_pixels`). ``index``: as in
    :func:`grid_cells`.
    """
    if config.resolution == "pixel":
        px = pixel_fields(bundle, held, grids, height, width, config, weights, curves)
        return jax.vmap(planes_of)(px) if planes else px
    out = grid_cells(bundle, held, grids, config, weights, curves, index)
    if planes:
        return jax.vmap(lambda f: planes_to_pixels(planes_of(f), height, width))(out)
    return jax.vmap(lambda f: grid_to_pixels(f, height, width))(out)


def planes_of(fields: Fields) -> Fields:
    """:class:`Fields` ``[..., m, n]`` per cell or pixel → planes: ``ctrl [m, n, h, w]``,
    ``prior`` and ``reason`` ``[m, h, w]``, ``category [h, w]`` (one contiguous plane per
    held object and control value: the layout the per-pixel stage streams through)."""
    spread, other = fields.spread, fields.other
    return Fields(
        jnp.moveaxis(fields.ctrl, (-2, -1), (0, 1)),
        jnp.moveaxis(fields.prior, -1, 0),
        jnp.moveaxis(fields.reason, -1, 0),
        fields.category,
        None if spread is None else jnp.moveaxis(spread, -1, 0),
        None if other is None else jnp.moveaxis(other, (-2, -1), (0, 1)),
    )


def planes_to_pixels(planes: Fields, height: int, width: int) -> Fields:
    """Planes on an ``h × w`` grid → on ``height × width`` pixels: control values and prior
    bilinearly in one pair of small matmuls (:func:`jaxrisk.core.stages.bilinear_planes`),
    ids from the cell under the pixel centre."""
    # control values and prior apart: slicing them out of one upsampled block would copy
    # the n planes (XLA materialises slices)
    ctrl = bilinear_planes(planes.ctrl, height, width)
    prior = bilinear_planes(planes.prior, height, width)
    reason = jax.vmap(lambda r: nearest(r, height, width))(planes.reason)
    up = lambda x: None if x is None else bilinear_planes(x, height, width)  # noqa: E731
    category = nearest(planes.category, height, width)
    return Fields(ctrl, prior, reason, category, up(planes.spread), up(planes.other))
