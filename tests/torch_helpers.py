"""Copying weights between the JAX RiskField and the PyTorch reference module."""

from jaxrisk.torch_reference import twin_of as torch_twin

__all__ = ["torch_twin"]
