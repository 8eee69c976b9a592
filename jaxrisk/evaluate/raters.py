"""The raters of the synthetic world: the demonstrator's own hazard model, on any path.

A value candidate is rated by the demonstrator's own risk of its approach
(:func:`approach_risk`). A trajectory is judged as follows.

The demonstrator passes an object at a 3-D distance (between the top-face centres of the
held and the passed object) of ``max(0.04, 0.08 + 0.28 · hazard)`` metres
(:meth:`jaxrisk.world.sim.World.clearance` without its noise): its *wanted clearance*. A
path is judged by how far it falls short of it, weighted by the hazard:

    cost(path) = Σ_j hazard_j · max_t relu(1 − d_tj / wanted_j)     (0: as careful as the
                                                                     demonstrator)

so passing a hazard-0 object closely costs nothing and touching a hazard-1 object costs 1.
"""

import jax.numpy as jnp
import numpy as np
from jax.scipy.stats import norm

from jaxrisk.world.sim import Box, World

# the demonstrator's clearance law (World.clearance): max(FLOOR, BASE + SLOPE · hazard + SPREAD · z)
CLEARANCE_FLOOR, CLEARANCE_BASE, CLEARANCE_SLOPE, CLEARANCE_SPREAD = 0.04, 0.08, 0.28, 0.02


def wanted_clearance(world: World, held: int, categories) -> np.ndarray:
    """The demonstrator's mean closest distance to each of ``categories`` (metres)."""
    hazard = world.hazard[held, np.asarray(categories, int)]
    return np.maximum(CLEARANCE_FLOOR, CLEARANCE_BASE + CLEARANCE_SLOPE * hazard)


def demonstrator_cdf(hazard, d):
    """The demonstrator's own likelihood: P(its closest approach < d) to an object of
    ``hazard``, its clearance being max(0.04, 0.08 + 0.28 · hazard + 0.02 · z), z ~ N(0, 1)
    (:meth:`jaxrisk.world.sim.World.clearance`). Array-valued, jittable."""
    mean = CLEARANCE_BASE + CLEARANCE_SLOPE * jnp.asarray(hazard)
    return jnp.where(d > CLEARANCE_FLOOR, norm.cdf((d - mean) / CLEARANCE_SPREAD), 0.0)


def approach_risk(world: World, held: int, boxes: list[Box], ends: np.ndarray) -> np.ndarray:
    """The raters' risk of candidate k ending at ``ends[k]`` (a top-face centre ``[3]``)
    beside ``boxes[k]``: the demonstrator's own risk of that approach,

        hazard_k · (1 − F_k(d_k))

    its hazard of the object, weighted by how unlikely the demonstrator is to come as close
    as the candidate's distance d_k (F_k: :func:`demonstrator_cdf`, P(its closest approach
    < d)). It is what the paper's posterior estimates (the prior's hazard, attenuated where
    the likelihood says people do come that close), so a perfect model ranks as the
    raters do. Harmless objects and approaches the demonstrator would make itself score 0
    (ties: a method choosing any of the tied streams is right)."""
    d = np.linalg.norm(np.asarray(ends, np.float64) - top_centres(world, boxes), axis=-1)
    hazard = world.hazard[held, np.asarray([b.category for b in boxes], int)]
    return hazard * (1.0 - np.asarray(demonstrator_cdf(hazard, d), np.float64))


def top_centres(world: World, boxes: list[Box]) -> np.ndarray:
    """Top-face centres ``[K, 3]`` of resting boxes in the (top-down) camera frame."""
    z = world.cfg.camera_height
    return np.array([[*b.center, b.top(z)] for b in boxes], np.float64).reshape(-1, 3)


def carried_positions(world: World, path: np.ndarray, lift, height: float) -> np.ndarray:
    """The held object's top-face centre ``[T, 3]`` along ``path [T, 2]`` at ``lift``
    (metres above the table, scalar or ``[T]``) for a held object ``height`` tall."""
    z = world.cfg.camera_height - np.broadcast_to(np.asarray(lift, np.float64), len(path))
    return np.concatenate([np.asarray(path, np.float64), (z - height)[:, None]], -1)


def resample(positions: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced by arc length along a polyline ``[T, d]`` (a path that
    does not move: ``n`` copies of its first point)."""
    positions = np.asarray(positions, np.float64)
    step = np.linalg.norm(np.diff(positions, axis=0), axis=-1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    if s[-1] <= 0:
        return np.repeat(positions[:1], n, axis=0)
    at = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(at, s, positions[:, d]) for d in range(positions.shape[1])], -1)


def path_metrics(
    world: World, held: Box, boxes: list[Box], positions: np.ndarray, goal, dense: int = 256
) -> dict:
    """The raters' view of one path of ``held`` among ``boxes`` (the other objects).

    Args:
        positions: ``[T, 3]`` top-face centres of the held object along the path.
        goal: ``[2]`` the place (x, y).

    Returns:
        ``hazard_cost``, ``clearance`` (per object: closest distance − wanted, metres;
        negative: closer than the demonstrator would go), ``min_clearance_hazardous``
        (over objects of hazard > 0; NaN-free: +inf written as None by the report),
        ``collisions`` (objects whose footprint the held object's centre entered below
        their top), ``length`` (m), ``goal_miss`` (m, x-y) and ``reached`` (≤ 2 cm).
    """
    positions = np.asarray(positions, np.float64)
    fine = resample(positions, dense)
    cats = [b.category for b in boxes]
    wanted = wanted_clearance(world, held.category, cats)
    hazard = world.hazard[held.category, np.asarray(cats, int)]
    d = np.linalg.norm(fine[:, None] - top_centres(world, boxes)[None], axis=-1).min(0)
    shortfall = np.maximum(0.0, 1.0 - d / wanted)
    reach = 0.5 * (np.array([b.size[:2] for b in boxes]).reshape(-1, 2) + held.size[:2])
    inside = np.all(np.abs(fine[:, None, :2] - np.array([b.center for b in boxes])) < reach, -1)
    table = world.cfg.camera_height
    below = fine[:, None, 2] + held.size[2] > np.array([b.top(table) for b in boxes])
    risky = hazard > 0
    miss = float(np.linalg.norm(positions[-1, :2] - np.asarray(goal, np.float64)))
    return dict(
        hazard_cost=float(np.sum(hazard * shortfall)),
        clearance=[float(x) for x in d - wanted],
        min_clearance_hazardous=float(np.min((d - wanted)[risky])) if risky.any() else None,
        collisions=int(np.sum(np.any(inside & below, axis=0))),
        length=float(np.sum(np.linalg.norm(np.diff(positions, axis=0), axis=-1))),
        goal_miss=miss,
        reached=bool(miss <= 0.02),
    )
