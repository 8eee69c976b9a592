"""PyTorch references for tests: the RiskField twin and tiny transformers DINOv3 models."""

from tests.torch_reference import twin_of as torch_twin


def tiny_dinov3(seed: int, perturb: float = 0.3, **options):
    """A transformers ``DINOv3ViTModel`` (c = 32, 2 layers, patch 8) in eval mode.

    ``perturb`` adds that much Gaussian noise to every weight, moving LayerScale (1), the
    LayerNorms (1, 0) and the zero biases off their init so that parity tests see them.
    """
    import torch
    import transformers

    torch.manual_seed(seed)
    base = dict(hidden_size=32, intermediate_size=48, num_hidden_layers=2, num_attention_heads=2)
    cfg = transformers.DINOv3ViTConfig(**{**base, "patch_size": 8, **options})
    model = transformers.DINOv3ViTModel(cfg).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(perturb * torch.randn_like(p))
    return model


__all__ = ["tiny_dinov3", "torch_twin"]
