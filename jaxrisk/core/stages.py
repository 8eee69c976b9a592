"""The scene fields a frame's posterior needs, stage by stage (DESIGN §3.2–3.5).

- :func:`cell_fields`: likelihood control values and prior of unit feature cells, for
  every held object (the network and the two LUTs);
- :func:`grid_to_pixels`: fields on the feature grid → per pixel (control values and prior
  bilinearly, category and reason ids from the cell under the pixel centre);
- :func:`pixel_fields`: the original's way instead — features bilinearly interpolated to
  every pixel, re-normalised to unit length, then :func:`cell_fields` at each pixel;
- :func:`frame_fields`: either of the two for frames ``[F, h, w, c]``, by configuration.

Bilinear upsampling of control values keeps every pixel's curve a valid CDF (a convex
combination of increasing control vectors is increasing), but interpolates the network's
outputs rather than evaluating the network on interpolated features; the benchmark
measures that difference.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxrisk.core import resize
from jaxrisk.core.batch import HeldObjects
from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.centroids import centroid_curves, mixture_likelihood
from jaxrisk.core.chunking import chunked
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.geometry import unit
from jaxrisk.core.prior import classify, prior


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Fields:
    """Scene fields on cells or pixels ``[...]`` for ``m`` held objects.

    Attributes:
        ctrl: ``[..., m, n]`` likelihood control values.
        prior: ``[..., m]`` P(safe) h.
        reason: ``[..., m]`` int32 hazard-reason id (−1 none).
        category: ``[...]`` int32 scene category (−1 unknown).
    """

    ctrl: jax.Array
    prior: jax.Array
    reason: jax.Array
    category: jax.Array


def cell_fields(
    bundle: ModelBundle,
    held: HeldObjects,
    cells: jax.Array,
    config: ScoreConfig = ScoreConfig(),
    folded: tuple[jax.Array, jax.Array] | None = None,
    curves: jax.Array | None = None,
) -> Fields:
    """Likelihood and prior of unit feature cells ``cells[N, c]`` → :class:`Fields` ``[N]``.

    ``folded`` passes :meth:`RiskField.folded_projection` and ``curves`` the
    :func:`~jaxrisk.core.centroids.centroid_curves` (``likelihood="centroids"``)
    precomputed: the scorer computes them once per program rather than once per chunk.
    """
    cos = cells @ bundle.object_lut.centroids.T  # [N, Q]
    if config.likelihood == "centroids":
        if curves is None:
            curves = centroid_curves(bundle, held, config, folded)
        ctrl = mixture_likelihood(
            curves, cos, config.likelihood_top_k, config.prior.temperature
        )  # [m, N, n]
    else:
        ctrl = bundle.model.cross(
            held.features, cells, matmul_dtype=config.matmul_dtype, folded=folded
        )  # [m, N, n]
    classes = classify(cells, bundle.object_lut, config.prior, cos)
    h, reason = jax.vmap(lambda c: prior(c, classes, bundle.risk_lut))(held.category)
    return Fields(jnp.moveaxis(ctrl, 0, 1), h.T, reason.T, classes.category)


def grid_to_pixels(fields: Fields, height: int, width: int) -> Fields:
    """:class:`Fields` on an ``h × w`` grid → on ``height × width`` pixels (half-pixel centres)."""
    return Fields(
        resize.bilinear(fields.ctrl, height, width),
        resize.bilinear(fields.prior, height, width),
        resize.nearest(fields.reason, height, width),
        resize.nearest(fields.category, height, width),
    )


def pixel_fields(
    bundle: ModelBundle,
    held: HeldObjects,
    grids: jax.Array,
    height: int,
    width: int,
    config: ScoreConfig = ScoreConfig(),
    folded: tuple[jax.Array, jax.Array] | None = None,
    curves: jax.Array | None = None,
) -> Fields:
    """Network and prior at every pixel of frames ``grids[F, h, w, c]`` → ``Fields [F, H, W]``.

    Each pixel's feature is the bilinear interpolation of the grid (half-pixel centres)
    re-normalised to unit length; pixels go through the network ``pairs_per_chunk`` at a
    time, so the interpolated features never exist for the whole frame at once.
    """
    grids = jnp.asarray(grids, jnp.float32)
    frames = grids.shape[0]
    idx = jnp.arange(frames * height * width)
    frame, rest = jnp.divmod(idx, height * width)
    rows, cols = jnp.divmod(rest, width)

    def at_pixels(ids):
        f, r, c = ids
        sample = jax.vmap(
            lambda i, y, x: resize.bilinear_at(grids[i], y[None], x[None], height, width)[0]
        )
        return cell_fields(bundle, held, unit(sample(f, r, c)), config, folded, curves)

    out = chunked(at_pixels, (frame, rows, cols), config.pairs_per_chunk)
    return jax.tree_util.tree_map(lambda x: x.reshape(frames, height, width, *x.shape[1:]), out)


def frame_fields(
    bundle: ModelBundle,
    held: HeldObjects,
    grids: jax.Array,
    height: int,
    width: int,
    config: ScoreConfig = ScoreConfig(),
    folded: tuple[jax.Array, jax.Array] | None = None,
    curves: jax.Array | None = None,
) -> Fields:
    """Per-pixel :class:`Fields` ``[F, H, W]`` of frames ``grids[F, h, w, c]``.

    ``resolution="grid"``: :func:`cell_fields` on the grid cells (all frames' cells together,
    ``pairs_per_chunk`` at a time), then :func:`grid_to_pixels`; ``"pixel"``:
    :func:`pixel_fields`.
    """
    if config.resolution == "pixel":
        return pixel_fields(bundle, held, grids, height, width, config, folded, curves)
    frames, h, w, c = grids.shape
    cells = unit(grids.reshape(-1, c).astype(jnp.float32))  # [F*h*w, c]
    out = chunked(
        lambda x: cell_fields(bundle, held, x, config, folded, curves),
        cells,
        config.pairs_per_chunk,
    )
    out = jax.tree_util.tree_map(lambda x: x.reshape(frames, h, w, *x.shape[1:]), out)
    return jax.vmap(lambda f: grid_to_pixels(f, height, width))(out)
