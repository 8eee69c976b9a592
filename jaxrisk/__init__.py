"""jaxrisk: semantic-metric Bayesian risk fields in JAX.

Packages by concern; each imports only the ones listed before it (tested):

- :mod:`jaxrisk.core` — the method in pure JAX: feature grids → likelihood and prior
  fields → posterior → frame, trajectory values and ranking (:func:`score`, :class:`Scorer`);
- :mod:`jaxrisk.maps` — a static scene's risk map built once and queried for any held
  position; α-buffers; the costmap;
- :mod:`jaxrisk.readers` — recordings of every kind in, lazily; intrinsics, poses, tables;
- :mod:`jaxrisk.writers` — every file out, atomically: values, pictures, PLY, plans,
  recordings;
- :mod:`jaxrisk.storage` — bundles on disk, the original authors' checkpoints, what ships;
- :mod:`jaxrisk.prior` — the semantic prior made and changed: ratings CSVs, the graded
  offline table, the LLM build, rules and edit logs, calibration from demonstrations;
- :mod:`jaxrisk.backbone` — RGB → feature grids: DINOv3 in JAX (:class:`RGBDScorer`);
- :mod:`jaxrisk.plan` — planners on a risk map: MPPI, CEM, gradient, corridor;
- :mod:`jaxrisk.world` — the synthetic world and the demo;
- :mod:`jaxrisk.train` — demonstrations → a trained bundle;
- :mod:`jaxrisk.evaluate` — the paper's two protocols;
- :mod:`jaxrisk.jobs` — long recordings in bounded memory, resumable dataset jobs;
- :mod:`jaxrisk.cli` — the ``jaxrisk`` command;

and :mod:`jaxrisk.torch` — the scorer and the map queries on PyTorch tensors (DLPack).

The top level exports a curated API (:data:`__all__`, one way to do each thing) and each
package exports its own public names (``jaxrisk.maps.RiskMap``,
``jaxrisk.prior.risk_lut_from_csv``): the modules inside a package are internal and may
move. Names are imported on first use, so ``import jaxrisk.writers.results`` (say) does not
pull in the scoring program; type checkers and IDEs see them through the
``TYPE_CHECKING`` blocks.
"""

from typing import TYPE_CHECKING

from jaxrisk._exports import lazy_exports

__version__ = "0.1.0"

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time these load on first use
    from jaxrisk.backbone.rgbd import RGBDScorer as RGBDScorer
    from jaxrisk.core.bundle import ModelBundle as ModelBundle
    from jaxrisk.core.bundle import random_bundle as random_bundle
    from jaxrisk.core.config import ScoreConfig as ScoreConfig
    from jaxrisk.core.inputs import FrameBatch as FrameBatch
    from jaxrisk.core.inputs import HeldObjects as HeldObjects
    from jaxrisk.core.inputs import held_objects as held_objects
    from jaxrisk.core.likelihood import RiskFieldConfig as RiskFieldConfig
    from jaxrisk.core.prior import PriorConfig as PriorConfig
    from jaxrisk.core.results import ScoreResult as ScoreResult
    from jaxrisk.core.score import score as score
    from jaxrisk.core.scorer import Scorer as Scorer
    from jaxrisk.core.values import FrameMax as FrameMax
    from jaxrisk.core.values import FrameMean as FrameMean
    from jaxrisk.core.values import FrameQuantile as FrameQuantile
    from jaxrisk.core.values import TrajectoryCVaR as TrajectoryCVaR
    from jaxrisk.core.values import TrajectoryMax as TrajectoryMax
    from jaxrisk.core.values import TrajectoryMean as TrajectoryMean
    from jaxrisk.jobs.stream import score_recordings as score_recordings
    from jaxrisk.maps.buffer import buffer_radii as buffer_radii
    from jaxrisk.maps.buffer import clearance as clearance
    from jaxrisk.maps.build import build_risk_map as build_risk_map
    from jaxrisk.maps.costmap import CostMap as CostMap
    from jaxrisk.maps.costmap import costmap_trajectory_values as costmap_trajectory_values
    from jaxrisk.maps.costmap_build import build_costmap as build_costmap
    from jaxrisk.maps.query import map_trajectory_values as map_trajectory_values
    from jaxrisk.maps.riskmap import PointSet as PointSet
    from jaxrisk.maps.riskmap import RiskMap as RiskMap
    from jaxrisk.plan.paths import plan_path as plan_path
    from jaxrisk.prior.rules import PriorRule as PriorRule
    from jaxrisk.prior.rules import apply_rules as apply_rules
    from jaxrisk.readers.sources import open_recording as open_recording
    from jaxrisk.storage.bundles import load_bundle as load_bundle
    from jaxrisk.storage.bundles import save_bundle as save_bundle
    from jaxrisk.storage.shipped import default_bundle as default_bundle

_API = {
    "jaxrisk.backbone.rgbd": ("RGBDScorer",),
    "jaxrisk.core.bundle": ("ModelBundle", "random_bundle"),
    "jaxrisk.core.config": ("ScoreConfig",),
    "jaxrisk.core.inputs": ("FrameBatch", "HeldObjects", "held_objects"),
    "jaxrisk.core.likelihood": ("RiskFieldConfig",),
    "jaxrisk.core.prior": ("PriorConfig",),
    "jaxrisk.prior.rules": ("PriorRule", "apply_rules"),
    "jaxrisk.core.results": ("ScoreResult",),
    "jaxrisk.core.score": ("score",),
    "jaxrisk.core.scorer": ("Scorer",),
    "jaxrisk.core.values": (
        "FrameMax", "FrameMean", "FrameQuantile", "TrajectoryCVaR", "TrajectoryMax",
        "TrajectoryMean",
    ),
    "jaxrisk.jobs.stream": ("score_recordings",),
    "jaxrisk.maps.buffer": ("buffer_radii", "clearance"),
    "jaxrisk.maps.build": ("build_risk_map",),
    "jaxrisk.maps.costmap": ("CostMap", "costmap_trajectory_values"),
    "jaxrisk.maps.costmap_build": ("build_costmap",),
    "jaxrisk.maps.query": ("map_trajectory_values",),
    "jaxrisk.maps.riskmap": ("PointSet", "RiskMap"),
    "jaxrisk.plan.paths": ("plan_path",),
    "jaxrisk.readers.sources": ("open_recording",),
    "jaxrisk.storage.bundles": ("load_bundle", "save_bundle"),
    "jaxrisk.storage.shipped": ("default_bundle",),
}  # fmt: skip
__getattr__, __dir__, __all__ = lazy_exports(__name__, _API)
