"""What a plan's outputs show, computed once: per-step values and clearance of the plan and
of the straight line, and the scene's risk image at a fixed distance (NumPy out).

Used by ``jaxrisk plan`` and the demo; :mod:`jaxrisk.writers.plans` turns the result into
files and pictures.
"""

import jax
import jax.numpy as jnp
import numpy as np

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.inputs import HeldObjects
from jaxrisk.maps.buffer import Buffer, clearance
from jaxrisk.maps.query import map_frame_values, map_trajectory_values, risk_at_distance
from jaxrisk.maps.riskmap import Observation, PointSet, RiskMap, build_risk_map_unchecked
from jaxrisk.plan.problem import PlanResult, straight_line

HAZARD_DISTANCE = 0.1  # metres: the risk images show each pixel's risk at this distance
_pixel_map = jax.jit(build_risk_map_unchecked)


def path_values(rmap: RiskMap, start, states, buffer: Buffer | None = None) -> dict:
    """A path ``[T, 3]`` after ``start`` on a one-held-object map: per step (start first)
    positions, frame values, validity and clearance; the trajectory risk of the T steps."""
    positions = np.concatenate([np.asarray(start, np.float32)[None], np.asarray(states)])
    steps = map_frame_values(rmap, jnp.asarray(positions)[:, None])
    traj = map_trajectory_values(rmap, jnp.asarray(states)[None, :, None])
    out = dict(
        positions=positions,
        values=np.asarray(steps.values)[:, 0],
        valid=np.asarray(steps.valid)[:, 0],
        risk=float(traj.trajectory_values[0, 0]),
        length=float(np.sum(np.linalg.norm(np.diff(positions, axis=0), axis=1))),
    )
    if buffer is not None:
        c = np.asarray(clearance(rmap, buffer, jnp.asarray(positions)[:, None]))[:, 0]
        out["clearance"] = c
        out["min_clearance"] = float(c[1:].min())
    return out


def plan_report(
    rmap: RiskMap, result: PlanResult, start, goal, buffer: Buffer | None = None
) -> dict:
    """The plan against the straight line, both as :func:`path_values`, and the samples."""
    start = jnp.asarray(start, jnp.float32)
    line = straight_line(start, jnp.asarray(goal, jnp.float32), result.states.shape[0])
    return dict(
        plan=path_values(rmap, start, result.states, buffer),
        line=path_values(rmap, start, line, buffer),
        samples=np.asarray(result.samples),
        cost=float(result.cost),
        history=np.asarray(result.history),
    )


def hazard_image(
    bundle: ModelBundle,
    features,
    depth,
    held: HeldObjects,
    intrinsics,
    valid=None,
    config: ScoreConfig = ScoreConfig(),
    distance: float = HAZARD_DISTANCE,
) -> tuple[np.ndarray, np.ndarray]:
    """Risk ``[H, W]`` of one frame's pixels for the first held object at ``distance``, and
    which pixels are valid."""
    obs = Observation(
        jnp.asarray(features)[None],
        jnp.asarray(depth)[None],
        jnp.asarray(intrinsics, jnp.float32),
        None,
        None if valid is None else jnp.asarray(valid)[None],
    )
    first = HeldObjects(held.features[:1], held.category[:1])
    pixels = _pixel_map(bundle, obs, first, config, PointSet("pixels"))
    height, width = np.shape(depth)
    risk = np.asarray(risk_at_distance(pixels, distance))[0].reshape(height, width)
    ok = np.asarray(pixels.weight > 0).reshape(height, width)
    return np.where(ok, risk, 0.0), ok


def picture_data(
    bundle: ModelBundle,
    observation: dict,
    held: HeldObjects,
    config: ScoreConfig,
    rmap: RiskMap,
    report: dict,
    start,
    goal,
) -> dict:
    """What :func:`jaxrisk.writers.plans.plan_figure` draws: the first frame's risk image at
    ``HAZARD_DISTANCE``, the map's points and their risk there, and the paths of ``report``."""
    valid = observation.get("valid")
    hazard, ok = hazard_image(
        bundle,
        observation["features"][0],
        observation["depth"][0],
        held,
        observation["intrinsics"],
        None if valid is None else valid[0],
        config,
    )
    return dict(
        hazard=hazard,
        valid=ok,
        points=np.asarray(rmap.points),
        point_risk=np.asarray(risk_at_distance(rmap, HAZARD_DISTANCE))[0],
        paths=dict(
            samples=report["samples"],
            plan=report["plan"]["positions"],
            line=report["line"]["positions"],
            start=np.asarray(start, np.float64),
            goal=np.asarray(goal, np.float64),
        ),
    )
