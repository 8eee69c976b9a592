"""jaxrisk: semantic-metric Bayesian risk fields in JAX.

The package is layered by the data flow:

- :mod:`jaxrisk.core` — the method in pure JAX: feature grids → likelihood and prior
  fields → posterior → frame, trajectory values and ranking (:func:`score`, :class:`Scorer`);
- :mod:`jaxrisk.backbone` — RGB → feature grids: DINOv3 in JAX (:class:`RGBDScorer`);
- :mod:`jaxrisk.plan` — planners on a risk map: MPPI, CEM, gradient (``plan_path``);
- :mod:`jaxrisk.io` — files in and out: bundles, original checkpoints, recordings, results;
- :mod:`jaxrisk.world` — the synthetic world, the offline prior, the demo, shipped data;
- :mod:`jaxrisk.train` — demonstrations → a trained bundle;
- :mod:`jaxrisk.cli` — the ``jaxrisk`` command.

Names below are imported on first use, so ``import jaxrisk.io.outputs`` (say) does not
pull in the scoring program.
"""

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "jaxrisk.core.batch": ("FrameBatch", "HeldObjects", "held_objects"),
    "jaxrisk.core.bezier": ("bernstein_basis", "bezier_cdf"),
    "jaxrisk.core.bundle": ("ModelBundle", "random_bundle"),
    "jaxrisk.core.buffer": ("Buffer", "buffer_radii", "clearance", "trajectory_clearance"),
    "jaxrisk.core.config": ("ScoreConfig",),
    "jaxrisk.core.costmap": ("CostMap", "costmap_frame_values", "costmap_trajectory_values"),
    "jaxrisk.core.costmap_build": ("build_costmap",),
    "jaxrisk.core.likelihood": ("RiskField", "RiskFieldConfig"),
    "jaxrisk.core.map_values": (
        "StepValues",
        "map_frame_values",
        "map_trajectory_values",
        "rank_rollouts",
    ),
    "jaxrisk.core.mapper": ("risk_map",),
    "jaxrisk.core.posterior": ("attenuated_prior", "viability_at"),
    "jaxrisk.core.prior": ("ObjectLUT", "PriorConfig", "RiskLUT"),
    "jaxrisk.core.prior_rules": ("PriorEdit", "PriorRule", "apply_rules"),
    "jaxrisk.core.radius": ("Crossing", "radius_at"),
    "jaxrisk.core.riskmap": ("Observation", "PointSet", "RiskMap", "build_map"),
    "jaxrisk.core.results": ("RiskImages", "ScoreResult"),
    "jaxrisk.core.score": ("score",),
    "jaxrisk.core.scorer": ("Scorer",),
    "jaxrisk.core.values": (
        "FrameMax",
        "FrameMean",
        "FrameQuantile",
        "FrameSmoothQuantile",
        "FrameSoftMax",
        "TrajectoryCVaR",
        "TrajectoryMax",
        "TrajectoryMean",
        "first_last",
    ),
    "jaxrisk.backbone.config": ("DINOv3Config",),
    "jaxrisk.backbone.dense": ("DenseConfig",),
    "jaxrisk.backbone.model": ("DINOv3",),
    "jaxrisk.backbone.rgbd": ("RGBDScorer", "score_rgbd"),
    "jaxrisk.io.bundles": ("load_bundle", "save_bundle"),
    "jaxrisk.io.maps": ("export_map",),
    "jaxrisk.io.sources": ("open_recording",),
    "jaxrisk.world.shipped": ("default_bundle",),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(importlib.import_module(_WHERE[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'jaxrisk' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
