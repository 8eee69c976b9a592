"""RGB → feature grids: the DINOv3 ViT in JAX (``config``, ``model``, ``loading`` and
``weights`` for Hugging Face checkpoints, ``preprocess``, ``dense`` for the shift trick) and
``rgbd``: RGB-D frames to risk values in one program."""

from jaxrisk.backbone.config import DINOv3Config
from jaxrisk.backbone.model import DINOv3

__all__ = ["DINOv3", "DINOv3Config"]
