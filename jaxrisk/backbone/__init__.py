"""DINOv3 ViT backbone in JAX: Hugging Face checkpoints, preprocessing, dense features."""

from jaxrisk.backbone.config import DINOv3Config, tiny_vit, vitl16, vits16
from jaxrisk.backbone.model import DINOv3

__all__ = ["DINOv3", "DINOv3Config", "tiny_vit", "vitl16", "vits16"]
