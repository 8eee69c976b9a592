"""The scoring configuration: everything that shapes the compiled program (all static)."""

import math
from dataclasses import dataclass

import jax

from jaxrisk.core.modes import (
    Distance,
    Likelihood,
    MatmulDtype,
    Modulation,
    Outputs,
    Resolution,
    RiskEstimate,
    Search,
    check_mode,
)
from jaxrisk.core.prior import PriorConfig
from jaxrisk.core.values import FrameQuantile, FrameStat, TrajectoryMean, TrajectoryStat


@jax.tree_util.register_static
@dataclass(frozen=True)
class ScoreConfig:
    """How a batch is scored: a static pytree (no leaves), so ``jax.jit(score)(bundle, batch,
    config)`` works as is — a new config means a new program.

    Attributes:
        distance: ``euclidean`` (paper; needs intrinsics and held positions) or ``depth``
            (camera on the held object, d = z; the original code).
        modulation: ``exp`` (paper, 1 − e^{−λd}(1 − h)) or ``gauss`` (original code).
        lam: λ of ``exp`` in 1/m.
        prior: category assignment (``top1`` / ``expected`` / ``vote``, temperature, τ).
        frame_stat: risk statistic of a frame over valid pixels.
        trajectory_stat: reduction of frame values over a trajectory.
        resolution: ``grid`` (network on the feature grid, then upsampled), ``pixel``
            (features upsampled, the network per pixel: the original) or ``cells`` (each
            feature cell one point at its pixels' mean position, weighted by their
            count, no upsampling; values only — for world-model frames,
            :mod:`jaxrisk.core.score`). A risk map chooses its points with
            :class:`~jaxrisk.PointSet`; ``cells`` builds it like ``grid``.
        outputs: ``values`` (planners: no images materialised) or ``images``.
        frames_per_chunk: frames processed together; memory is bounded by this, not t.
        pairs_per_chunk: (held, cell) pairs per network call inside a chunk.
        queries_per_chunk: held positions a risk map scores together (fewer for large
            maps: at most ~2²¹ point risks per chunk).
        matmul_dtype: ``float32`` or ``bfloat16`` (faster, approximate) network matmuls.
        likelihood: ``network`` (default: the network on every cell) or ``centroids``
            (opt-in, fast: the network once per held object × LUT centroid, each cell
            the curve of its nearest centroid or a mixture; :mod:`jaxrisk.core.stages`).
        likelihood_top_k: centroids mixed per cell with ``centroids`` (1: the nearest),
            weighted by softmax(``likelihood_temperature`` · cosine).
        likelihood_temperature: the softmax temperature of that mixture (its own: the
            prior's ``PriorConfig.temperature`` weighs the prior's ``expected`` mode).
        risk: ``single`` (the paper: the bundle's network), ``mean`` (an ensemble
            bundle's mean control values per cell) or ``upper`` (the mean moved ``kappa``
            standard deviations of the members towards danger: lower control values,
            kept non-decreasing in [0, 1]; a risk-averse bound for planners).
        kappa: κ of ``upper``.
        search: the nearest-centroid search behind categories and the centroid
            likelihood: ``exact`` (every centroid) or ``shortlist`` (opt-in, approximate,
            fast at the paper's size: per frame, the ``search_per_block`` centroids
            nearest each of its ``search_pool × search_pool`` blocks of cells by cosine in
            ``search_dims`` principal directions, then exact cosines to those;
            :mod:`jaxrisk.core.search`). Not with ``resolution="pixel"``.
        search_dims: principal directions of the shortlist's approximate cosines.
        search_per_block: centroids each block adds to its frame's shortlist.
        search_pool: cells pooled per side into one block for the approximate cosines.
    """

    distance: Distance = "euclidean"
    modulation: Modulation = "exp"
    lam: float = 0.5
    prior: PriorConfig = PriorConfig()
    frame_stat: FrameStat = FrameQuantile(0.75)
    trajectory_stat: TrajectoryStat = TrajectoryMean()
    resolution: Resolution = "grid"
    outputs: Outputs = "values"
    frames_per_chunk: int = 1
    pairs_per_chunk: int = 2048
    queries_per_chunk: int = 512
    matmul_dtype: MatmulDtype = "float32"
    likelihood: Likelihood = "network"
    likelihood_top_k: int = 1
    likelihood_temperature: float = 20.0
    risk: RiskEstimate = "single"
    kappa: float = 1.0
    search: Search = "exact"
    search_dims: int = 64
    search_per_block: int = 1
    search_pool: int = 2

    def __post_init__(self):
        modes = dict(
            distance=Distance,
            modulation=Modulation,
            resolution=Resolution,
            outputs=Outputs,
            matmul_dtype=MatmulDtype,
            likelihood=Likelihood,
            risk=RiskEstimate,
            search=Search,
        )
        for name, mode in modes.items():
            check_mode(f"ScoreConfig.{name}", getattr(self, name), mode)
        for name in (
            "frames_per_chunk",
            "pairs_per_chunk",
            "queries_per_chunk",
            "likelihood_top_k",
            "search_dims",
            "search_per_block",
            "search_pool",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"ScoreConfig.{name} must be an int ≥ 1, got {value!r}")
        t = self.likelihood_temperature
        if isinstance(t, bool) or not isinstance(t, int | float) or not 0 < t < math.inf:
            raise ValueError(
                f"ScoreConfig.likelihood_temperature must be a finite number > 0, got {t!r}"
            )
        kappa = self.kappa
        if isinstance(kappa, bool) or not isinstance(kappa, int | float) or not 0 <= kappa < 1e9:
            raise ValueError(f"ScoreConfig.kappa must be a finite number ≥ 0, got {kappa!r}")
        if self.risk != "single" and self.likelihood != "network":
            raise ValueError(
                f"ScoreConfig.risk={self.risk!r} needs likelihood='network' (an ensemble's "
                "members run on every cell)"
            )
        if self.resolution == "cells" and self.outputs != "values":
            raise ValueError(
                "ScoreConfig(resolution='cells') scores values only (one point per feature "
                "cell: there are no pixel images); use resolution='grid' for outputs='images'"
            )
        if not self.lam > 0:
            raise ValueError(f"ScoreConfig.lam must be > 0, got {self.lam}")
        if not isinstance(self.prior, PriorConfig):
            raise TypeError(f"ScoreConfig.prior must be a PriorConfig, got {self.prior!r}")
        if self.search == "shortlist" and self.resolution == "pixel":
            raise ValueError(
                "ScoreConfig(search='shortlist') shortlists centroids per frame from its "
                "feature cells; resolution='pixel' searches every pixel: use 'grid' or 'cells'"
            )
