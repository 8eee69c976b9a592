"""jaxrisk: semantic-metric Bayesian risk fields in JAX.

Packages by concern; each imports only the ones listed before it (tested):

- :mod:`jaxrisk.core` — the method in pure JAX: feature grids → likelihood and prior
  fields → posterior → frame, trajectory values and ranking (:func:`score`, :class:`Scorer`);
- :mod:`jaxrisk.maps` — a static scene's risk map built once and queried for any held
  position; α-buffers; the costmap;
- :mod:`jaxrisk.writers` — every file out, atomically: values, pictures, PLY, plans;
- :mod:`jaxrisk.readers` — recordings of every kind in, lazily; intrinsics, poses, tables;
- :mod:`jaxrisk.storage` — bundles on disk, the original authors' checkpoints, what ships;
- :mod:`jaxrisk.backbone` — RGB → feature grids: DINOv3 in JAX (:class:`RGBDScorer`);
- :mod:`jaxrisk.plan` — planners on a risk map: MPPI, CEM, gradient, corridor;
- :mod:`jaxrisk.world` — the synthetic world, the offline prior, the demo;
- :mod:`jaxrisk.train` — demonstrations → a trained bundle;
- :mod:`jaxrisk.evaluate` — the paper's two protocols;
- :mod:`jaxrisk.jobs` — long recordings in bounded memory, resumable dataset jobs;
- :mod:`jaxrisk.cli` — the ``jaxrisk`` command.

Names below are imported on first use, so ``import jaxrisk.writers.results`` (say) does
not pull in the scoring program. Module paths of the previous release (``jaxrisk.io.*``,
``jaxrisk.core.riskmap``, …) still import, with a ``DeprecationWarning``.
"""

import importlib

from jaxrisk import _moved

__version__ = "0.1.0"
_moved.install_aliases()

_EXPORTS = {
    "jaxrisk.core.inputs": ("FrameBatch", "HeldObjects", "held_objects"),
    "jaxrisk.core.bezier": ("bernstein_basis", "bezier_cdf"),
    "jaxrisk.core.bundle": ("ModelBundle", "random_bundle"),
    "jaxrisk.maps.buffer": ("Buffer", "buffer_radii", "clearance", "trajectory_clearance"),
    "jaxrisk.core.config": ("ScoreConfig",),
    "jaxrisk.maps.costmap": ("CostMap", "costmap_frame_values", "costmap_trajectory_values"),
    "jaxrisk.maps.costmap_build": ("build_costmap",),
    "jaxrisk.core.likelihood": ("RiskField", "RiskFieldConfig"),
    "jaxrisk.maps.query": (
        "StepValues",
        "map_frame_values",
        "map_trajectory_values",
        "rank_rollouts",
    ),
    "jaxrisk.maps.build": ("risk_map",),
    "jaxrisk.core.posterior": ("attenuated_prior", "viability_at"),
    "jaxrisk.core.prior": ("ObjectLUT", "PriorConfig", "RiskLUT"),
    "jaxrisk.core.prior_rules": ("PriorEdit", "PriorRule", "apply_rules"),
    "jaxrisk.maps.radius": ("Crossing", "radius_at"),
    "jaxrisk.maps.riskmap": ("Observation", "PointSet", "RiskMap", "build_map"),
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
    "jaxrisk.storage.bundles": ("load_bundle", "save_bundle"),
    "jaxrisk.writers.maps": ("export_map",),
    "jaxrisk.readers.sources": ("open_recording",),
    "jaxrisk.storage.shipped": ("default_bundle",),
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
