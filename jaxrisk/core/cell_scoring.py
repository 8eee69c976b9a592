"""Cell-level scoring, ``ScoreConfig(resolution="cells")``: each feature cell one point.

For world-model rollouts — ``b × t`` imagined frames that all differ, so no risk map can
be shared — the per-pixel stage at full resolution is most of a frame's cost. Here each
feature cell is one scene point at the mean camera-frame position of its valid pixels
(those whose centre falls in the cell, as ids are resized), weighted by their count,
with the cell's own control values and prior (no upsampling); the frame value is the
weighted statistic over the cells, as for a risk map's ``cells`` point set. With
``distance="depth"`` the point's distance is its pixels' mean depth. Values only.

Everything else is the scorer's: corrupt frames (a non-finite feature) are invalid at
EMPTY_RISK, a non-finite held position makes its frame invalid, and the gradient with
respect to held positions flows through the distances.
"""

import jax
import jax.numpy as jnp

from jaxrisk.core.bezier import bezier_cdf
from jaxrisk.core.geometry import back_project, valid_depth
from jaxrisk.core.points import cell_segments
from jaxrisk.core.posterior import attenuated_prior, point_distance, risk, viability
from jaxrisk.core.stages import Fields
from jaxrisk.core.values import EMPTY_RISK


def cell_points(depth, intrinsics, valid, h: int, w: int, distance: str):
    """The cells' points ``[h·w, 3]`` (mean of their valid pixels; camera frame) and weights
    ``[h·w]`` (valid pixels per cell) of one frame's depth ``[H, W]``."""
    height, width = depth.shape
    ok = valid_depth(depth, valid)
    safe = jnp.where(ok, depth, 1.0)
    if distance == "euclidean":
        px = back_project(safe, intrinsics)  # [H, W, 3]
    else:  # the distance is the depth: a point at (0, 0, z), the held object at the origin
        px = jnp.stack([jnp.zeros_like(safe), jnp.zeros_like(safe), safe], axis=-1)
    segment = cell_segments(1, h, w, height, width)
    ones = ok.reshape(-1).astype(jnp.float32)
    weight = jax.ops.segment_sum(ones, segment, h * w)
    total = jax.ops.segment_sum(px.reshape(-1, 3) * ones[:, None], segment, h * w)
    return total / jnp.where(weight > 0, weight, 1.0)[:, None], weight


def cell_frame(fields: Fields, depth, intrinsics, position, valid, *, max_distance, config):
    """One frame: cell fields (``ctrl [h, w, m, n]``, ``prior [h, w, m]``) → per held object
    its value and validity ``[m]``."""
    h, w, m, n = fields.ctrl.shape
    points, weight = cell_points(depth, intrinsics, valid, h, w, config.distance)
    ctrl, prior = fields.ctrl.reshape(h * w, m, n), fields.prior.reshape(h * w, m)

    def held(ctrl, prior, x):  # [P, n], [P], [3]
        finite = jnp.all(jnp.isfinite(x))
        d = point_distance(points, jnp.where(finite, x, 0.0))
        g = bezier_cdf(ctrl, d, max_distance)
        r = risk(viability(g, attenuated_prior(prior, d, config.modulation, config.lam)))
        counted = (weight > 0) & jnp.isfinite(r) & finite
        value = config.frame_stat(jnp.where(counted, r, EMPTY_RISK), counted, weight)
        return dict(value=value, valid=jnp.any(counted))

    return jax.vmap(held, in_axes=(1, 1, 0))(ctrl, prior, position)
