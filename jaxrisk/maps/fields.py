"""A map's points as data for display and export: the used points (weight > 0) with their
risk for one held object — at a position, or at contact — and their α-ball radius."""

import jax.numpy as jnp
import numpy as np

from jaxrisk.maps.buffer import Buffer, buffer_radii
from jaxrisk.maps.query import point_risk
from jaxrisk.maps.riskmap import RiskMap


def held_index(rmap: RiskMap, held: int) -> int:
    """``held`` as an index in ``[0, m)`` (negative counts from the end)."""
    if not (isinstance(held, int) and -rmap.m <= held < rmap.m):
        raise ValueError(f"held must be an index in [0, {rmap.m}), got {held!r}")
    return held % rmap.m


def contact_risk(rmap: RiskMap) -> jnp.ndarray:
    """Risk ``[m, P]`` of every point with the held object on it: r_p(X_p) = 1 − ctrl_0 · h_p."""
    return 1.0 - rmap.ctrl[..., 0] * rmap.prior


def map_point_fields(
    rmap: RiskMap,
    position=None,
    held: int = 0,
    alpha: float = 0.1,
    buffer: Buffer | None = None,
) -> dict:
    """The map's used points (weight > 0) with their risk and α-ball radius for ``held``.

    Args:
        rmap: the map.
        position: ``[3]`` world position of the held object for the risk; None: at contact
            (d = 0), each point's worst case.
        held: which held object.
        alpha, buffer: the buffer level, or a precomputed :func:`buffer_radii`.

    Returns:
        ``used [P]`` (bool), ``points [U, 3]``, ``risk [U]``, ``radius [U]`` (never safe:
        inf) and ``where`` (the position in words).
    """
    held = held_index(rmap, held)
    buffer = buffer_radii(rmap, alpha) if buffer is None else buffer
    used = np.asarray(rmap.weight) > 0
    if position is None:
        r = np.asarray(contact_risk(rmap))[held][used]
        where = "at contact (d = 0)"
    else:
        position = np.asarray(position, np.float32)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise ValueError(f"position must be a finite [3] array, got {position!r}")
        x = jnp.broadcast_to(jnp.asarray(position), (rmap.m, 3))
        r = np.asarray(point_risk(rmap, x))[held][used]
        where = f"with the held object at {tuple(float(v) for v in position)}"
    return dict(
        used=used,
        points=np.asarray(rmap.points, np.float32)[used],
        risk=np.asarray(r, np.float32),
        radius=np.asarray(buffer.radius[held], np.float32)[used],
        where=where,
    )
