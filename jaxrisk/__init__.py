"""jaxrisk: semantic-metric Bayesian risk fields in JAX.

The functional core scores ``b`` videos × ``t`` frames × ``m`` held objects in one jitted
call (:class:`jaxrisk.Scorer`); :class:`jaxrisk.RGBDScorer` adds the DINOv3 backbone in
front, RGB-D frames to values in one program.
"""

from jaxrisk.backbone import DINOv3, DINOv3Config
from jaxrisk.backbone.dense import DenseConfig
from jaxrisk.bezier import Crossing, bernstein_basis, bezier_cdf, radius_at, viability_at
from jaxrisk.bundle import ModelBundle, random_bundle
from jaxrisk.checkpoint import load_bundle, save_bundle
from jaxrisk.likelihood import RiskField, RiskFieldConfig, paper, small, tiny
from jaxrisk.prior import ObjectLUT, PriorConfig, RiskLUT
from jaxrisk.rgbd import RGBDScorer
from jaxrisk.scorer import HeldObjects, RiskImages, ScoreConfig, Scorer, ScoreResult
from jaxrisk.values import (
    FrameMax,
    FrameMean,
    FrameQuantile,
    TrajectoryCVaR,
    TrajectoryMax,
    TrajectoryMean,
    first_last,
)

__version__ = "0.1.0"

__all__ = [
    "Crossing",
    "DINOv3",
    "DINOv3Config",
    "DenseConfig",
    "FrameMax",
    "FrameMean",
    "FrameQuantile",
    "HeldObjects",
    "ModelBundle",
    "ObjectLUT",
    "PriorConfig",
    "RiskField",
    "RGBDScorer",
    "RiskFieldConfig",
    "RiskImages",
    "RiskLUT",
    "ScoreConfig",
    "ScoreResult",
    "Scorer",
    "TrajectoryCVaR",
    "TrajectoryMax",
    "TrajectoryMean",
    "bernstein_basis",
    "bezier_cdf",
    "first_last",
    "load_bundle",
    "paper",
    "radius_at",
    "random_bundle",
    "save_bundle",
    "small",
    "tiny",
    "viability_at",
]
