"""The modes that shape a compiled program, typed once and checked in one place.

Each mode is a ``Literal`` type; configs and the few public functions that take a mode
string call :func:`check_mode`, so every bad value gets the same message naming the
option, the value seen and the choices. Also the one constant every layer shares,
:data:`EMPTY_RISK` (this module imports no JAX, so writers read it too).
"""

from typing import Literal, get_args

EMPTY_RISK = 1.0
"""The value of a frame with no valid point, and of an invalid step: the riskiest value, so
that missing or corrupt data never makes a rollout look safer."""

Distance = Literal["euclidean", "depth"]
"""``euclidean`` (paper: back-projected 3-D distance) or ``depth`` (camera on the held object)."""

Modulation = Literal["exp", "gauss"]
"""Distance attenuation of the prior: ``exp`` (paper, λ) or ``gauss`` (original code)."""

Resolution = Literal["grid", "pixel", "cells"]
"""Where the network and the prior run: on the feature grid, or at every pixel."""

Outputs = Literal["values", "images"]
"""``values`` (no images materialised) or ``images`` (per-pixel outputs too)."""

PriorMode = Literal["top1", "expected", "vote"]
"""Category assignment: nearest centroid, expectation over the top-k, or top-k vote."""

Likelihood = Literal["network", "centroids"]
"""The likelihood of a cell: the network, or the curves of its nearest LUT centroids."""

Search = Literal["exact", "shortlist"]
"""The nearest-centroid search: every centroid, or a shortlist per frame (approximate)."""

MatmulDtype = Literal["float32", "bfloat16"]
"""Matmul input dtype of both networks (accumulation is always float32)."""

RiskEstimate = Literal["single", "mean", "upper"]
"""``single``: the bundle's network (the paper); ``mean``: an ensemble's mean control
values; ``upper``: the mean moved κ standard deviations towards danger (risk-averse)."""


def check_mode(name: str, value, mode) -> str:
    """Return ``value`` if it is one of the choices of the ``Literal`` type ``mode``.

    Raises:
        ValueError: naming ``name``, the value seen and the choices.
    """
    choices = get_args(mode)
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")
    return value
