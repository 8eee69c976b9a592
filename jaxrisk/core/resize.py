"""Feature grid → pixel resampling (half-pixel centres, as ``align_corners=False``).

Grid cell i of an ``h``-cell axis covers pixels [i·H/h, (i+1)·H/h); pixel Y samples the
grid at s = (Y + 0.5)·h/H − 0.5, clamped to [0, h − 1], which is what PyTorch's
``interpolate(mode="bilinear", align_corners=False)`` and ``jax.image.resize`` do when
upsampling. Discrete ids take the cell under the pixel *centre*, floor((Y + 0.5)·h/H)
(PyTorch's ``nearest-exact``), the cell with the larger bilinear weight. Weights and
indices are NumPy constants: one program per shape.
"""

import jax
import jax.numpy as jnp
import numpy as np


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
