"""RGB → feature grids: the DINOv3 ViT in JAX (``config``, ``model``, ``loading`` and
``weights`` for Hugging Face checkpoints, ``preprocess``, ``dense`` for the shift trick) and
``rgbd``: RGB-D frames to risk values in one program."""

from typing import TYPE_CHECKING

from jaxrisk._exports import lazy_exports

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time names load on first use
    from jaxrisk.backbone.config import DINOv3Config as DINOv3Config
    from jaxrisk.backbone.dense import DenseConfig as DenseConfig
    from jaxrisk.backbone.loading import read_checkpoint as read_checkpoint
    from jaxrisk.backbone.model import DINOv3 as DINOv3
    from jaxrisk.backbone.rgbd import RGBDScorer as RGBDScorer
    from jaxrisk.backbone.rgbd import score_rgbd as score_rgbd

_API = {
    "jaxrisk.backbone.config": ("DINOv3Config",),
    "jaxrisk.backbone.model": ("DINOv3",),
    "jaxrisk.backbone.dense": ("DenseConfig",),
    "jaxrisk.backbone.rgbd": ("RGBDScorer", "score_rgbd"),
    "jaxrisk.backbone.loading": ("read_checkpoint",),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _API)
