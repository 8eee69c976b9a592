"""The method in pure JAX: feature grids → scene fields → posterior → values.

Modules, in pipeline order: ``geometry`` (unit vectors, back-projection), ``likelihood``
(the RiskField network, on ``nn`` and ``inference``), ``bezier`` (its CDF), ``prior``
(object and risk LUTs and their look-up; :mod:`jaxrisk.prior` builds and edits them),
``search`` (the nearest-centroid search: exact, or a shortlist per frame), ``stages``
(cell fields by the network or the centroid likelihood, grid → pixel resampling, pixel
fields), ``points``
(scene points, pooling), ``posterior`` (distance, attenuated prior, viability, risk),
``values`` (frame and trajectory statistics, exact and smooth quantiles), ``score`` (the
pure scoring function, cell-level scoring included) and ``scorer`` (its checked, jitted
wrapper; ``sharding`` splits the rollouts over devices); the pytrees ``bundle`` (model +
LUTs), ``inputs`` (frames and held objects) and ``results`` (outputs); ``config``,
``modes``, ``checks``, ``hardware``, ``chunking`` and ``budget`` (the memory budget
every count is checked against) support them.
"""

from typing import TYPE_CHECKING

from jaxrisk._exports import lazy_exports

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time names load on first use
    from jaxrisk.core.budget import memory_budget as memory_budget
    from jaxrisk.core.bundle import ModelBundle as ModelBundle
    from jaxrisk.core.bundle import random_bundle as random_bundle
    from jaxrisk.core.config import ScoreConfig as ScoreConfig
    from jaxrisk.core.hardware import Bfloat16Warning as Bfloat16Warning
    from jaxrisk.core.hardware import native_bfloat16 as native_bfloat16
    from jaxrisk.core.inputs import FrameBatch as FrameBatch
    from jaxrisk.core.inputs import HeldObjects as HeldObjects
    from jaxrisk.core.inputs import held_objects as held_objects
    from jaxrisk.core.likelihood import RiskField as RiskField
    from jaxrisk.core.likelihood import RiskFieldConfig as RiskFieldConfig
    from jaxrisk.core.nn import Network as Network
    from jaxrisk.core.nn import cast_kernels as cast_kernels
    from jaxrisk.core.prior import Classes as Classes
    from jaxrisk.core.prior import ObjectLUT as ObjectLUT
    from jaxrisk.core.prior import PriorConfig as PriorConfig
    from jaxrisk.core.prior import RiskLUT as RiskLUT
    from jaxrisk.core.prior import classify as classify
    from jaxrisk.core.results import ScoreResult as ScoreResult
    from jaxrisk.core.scorer import Scorer as Scorer
    from jaxrisk.core.search import SearchIndex as SearchIndex
    from jaxrisk.core.search import search_index as search_index
    from jaxrisk.core.sharding import rollout_mesh as rollout_mesh
    from jaxrisk.core.stages import cell_fields as cell_fields
    from jaxrisk.core.stages import grid_cells as grid_cells
    from jaxrisk.core.values import FrameMax as FrameMax
    from jaxrisk.core.values import FrameMean as FrameMean
    from jaxrisk.core.values import FrameQuantile as FrameQuantile
    from jaxrisk.core.values import TrajectoryCVaR as TrajectoryCVaR
    from jaxrisk.core.values import TrajectoryMax as TrajectoryMax
    from jaxrisk.core.values import TrajectoryMean as TrajectoryMean

_API = {
    "jaxrisk.core.bundle": ("ModelBundle", "random_bundle"),
    "jaxrisk.core.config": ("ScoreConfig",),
    "jaxrisk.core.inputs": ("FrameBatch", "HeldObjects", "held_objects"),
    "jaxrisk.core.likelihood": ("RiskField", "RiskFieldConfig"),
    "jaxrisk.core.prior": ("Classes", "ObjectLUT", "PriorConfig", "RiskLUT", "classify"),
    "jaxrisk.core.results": ("ScoreResult",),
    "jaxrisk.core.scorer": ("Scorer",),
    "jaxrisk.core.search": ("SearchIndex", "search_index"),
    "jaxrisk.core.values": (
        "FrameMax",
        "FrameMean",
        "FrameQuantile",
        "TrajectoryCVaR",
        "TrajectoryMax",
        "TrajectoryMean",
    ),
    "jaxrisk.core.sharding": ("rollout_mesh",),
    "jaxrisk.core.stages": ("cell_fields", "grid_cells"),
    "jaxrisk.core.hardware": ("Bfloat16Warning", "native_bfloat16"),
    "jaxrisk.core.budget": ("memory_budget",),
    "jaxrisk.core.nn": ("Network", "cast_kernels"),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _API)
