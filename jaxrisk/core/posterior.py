"""The posterior per pixel, written for one frame and one held object.

distance d → likelihood g = bezier_cdf(ctrl, d) → attenuated prior h'(d) →
viability v = g · h' → risk r = 1 − v. :func:`posterior` composes the named steps for a
frame; the scorer vmaps it over held objects and frames.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxrisk.core.bezier import bezier_cdf
from jaxrisk.core.geometry import valid_depth
from jaxrisk.core.modes import Distance, Modulation, check_mode


def pixel_distance(
    depth: jax.Array,
    intrinsics: jax.Array,
    position: jax.Array | None,
    mode: Distance = "euclidean",
) -> jax.Array:
    """Distance from each pixel's 3-D point to the held object.

    ``euclidean``: ‖back_project(u, v, z) − position‖ (see :mod:`jaxrisk.core.geometry`
    for the pixel convention). ``depth``: the camera rides on the held object, d = z.

    Args:
        depth: ``[H, W]`` metres.
        intrinsics: ``[4]`` = (fx, fy, cx, cy) in pixels of this ``H × W`` image.
        position: ``[3]`` held-object position in the camera frame (``euclidean`` only).
        mode: ``euclidean`` or ``depth``.

    Returns:
        ``[H, W]`` distances (non-finite where the depth or position is).
    """
    if check_mode("distance", mode, Distance) == "depth":
        return depth
    # back_project and point_distance written out per coordinate (the same arithmetic in
    # the same order): no [H, W, 3] array, one elementwise pass
    depth = jnp.asarray(depth)
    fx, fy, cx, cy = (intrinsics[..., i, None, None] for i in range(4))
    u = jnp.arange(depth.shape[-1], dtype=depth.dtype)[None, :]
    v = jnp.arange(depth.shape[-2], dtype=depth.dtype)[:, None]
    dx = (u - cx) * depth / fx - position[..., 0, None, None]
    dy = (v - cy) * depth / fy - position[..., 1, None, None]
    dz = depth - position[..., 2, None, None]
    return _norm(dx * dx + dy * dy + dz * dz)


def point_distance(points: jax.Array, position: jax.Array) -> jax.Array:
    """‖X − x‖ of points ``[..., 3]`` to a position ``[3]``, with a finite gradient at 0."""
    offset = points - position
    return _norm(jnp.sum(offset * offset, axis=-1))


def _norm(s: jax.Array) -> jax.Array:
    """√s with a finite gradient at s = 0 (the double where: the held object on a point)."""
    nonzero = s > 0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, s, 1.0)), 0.0)


def attenuated_prior(
    prior: jax.Array, distance: jax.Array, modulation: Modulation = "exp", lam: float = 0.5
) -> jax.Array:
    """h'(d) = 1 − e^{−λd}(1 − h) (``exp``, paper) or 1 − e^{−d²}(1 − h) (``gauss``).

    Both equal h at d = 0 and tend to 1 far away.
    """
    if check_mode("modulation", modulation, Modulation) == "exp":
        decay = jnp.exp(-lam * distance)
    else:
        decay = jnp.exp(-jnp.square(distance))
    return 1.0 - decay * (1.0 - prior)


def viability(likelihood: jax.Array, attenuated: jax.Array) -> jax.Array:
    """v = g · h'."""
    return likelihood * attenuated


def risk(v: jax.Array) -> jax.Array:
    """r = 1 − v."""
    return 1.0 - v


def viability_at(
    ctrl: jax.Array,
    prior: jax.Array,
    distance: jax.Array,
    max_distance: float,
    modulation: Modulation = "exp",
    lam: float = 0.5,
) -> jax.Array:
    """The viability curve v(d) = g(d; ctrl) · h'(d; h) of ``ctrl[..., n]`` and ``prior[...]``."""
    g = bezier_cdf(ctrl, distance, max_distance)
    return viability(g, attenuated_prior(prior, distance, modulation, lam))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Posterior:
    """Per-pixel posterior of one frame and held object, each ``[H, W]``.

    Attributes:
        distance: d in metres.
        likelihood: g(d).
        attenuated: h'(d).
        viability: v = g · h'.
        risk: r = 1 − v.
        valid: depth usable and held position finite; other pixels hold placeholders.
    """

    distance: jax.Array
    likelihood: jax.Array
    attenuated: jax.Array
    viability: jax.Array
    risk: jax.Array
    valid: jax.Array


def posterior(
    ctrl: jax.Array,
    prior: jax.Array,
    depth: jax.Array,
    intrinsics: jax.Array,
    position: jax.Array,
    valid: jax.Array | None = None,
    *,
    max_distance: float,
    distance: Distance = "euclidean",
    modulation: Modulation = "exp",
    lam: float = 0.5,
    ctrl_axis: int = -1,
) -> Posterior:
    """The posterior of one frame for one held object.

    Args:
        ctrl: ``[H, W, n]`` control values per pixel (``ctrl_axis=0``: planes ``[n, H, W]``).
        prior: ``[H, W]`` P(safe) per pixel.
        depth: ``[H, W]`` metres; ≤ 0, NaN or inf is invalid.
        intrinsics: ``[4]`` (fx, fy, cx, cy).
        position: ``[3]`` held-object position (camera frame); non-finite makes the frame
            invalid.
        valid: optional ``[H, W]`` bool mask of usable pixels.
        max_distance: D of the likelihood model.
        distance, modulation, lam: see :class:`jaxrisk.ScoreConfig`.

    Invalid pixels are evaluated on placeholder inputs (depth 1 m, position 0), so neither
    a value nor a gradient of a valid pixel can become NaN through them.
    """
    finite_position = jnp.all(jnp.isfinite(position))
    ok = valid_depth(depth, valid) & finite_position
    d = pixel_distance(
        jnp.where(ok, depth, 1.0), intrinsics, jnp.where(finite_position, position, 0.0), distance
    )
    ok = ok & jnp.isfinite(d)
    d = jnp.where(ok, d, 0.0)
    g = bezier_cdf(ctrl, d, max_distance, axis=ctrl_axis)
    attenuated = attenuated_prior(prior, d, modulation, lam)
    v = viability(g, attenuated)
    return Posterior(d, g, attenuated, v, risk(v), ok)
