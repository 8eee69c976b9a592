"""What scoring returns: per-pixel images and values (pytrees)."""

from dataclasses import dataclass

import jax


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class RiskImages:
    """Per-pixel outputs. Invalid pixels: risk 1, viability 0, likelihood 0 (see ``valid``).

    Attributes:
        risk, viability, likelihood: ``[b, t, m, H, W]`` float32: r, v, g(d).
        prior: ``[b, t, m, H, W]`` float32: the semantic prior h = P(safe) (not attenuated).
        reason: ``[b, t, m, H, W]`` int32 reason id (−1 none).
        category: ``[b, t, H, W]`` int32 scene category (−1 unknown).
        valid: ``[b, t, m, H, W]`` bool: depth valid and held position finite.
        spread: ``[b, t, m, H, W]`` float32 with an ensemble (``ScoreConfig.risk``
            ``mean``/``upper``): the std over its members of the control values, averaged
            over the n controls — where the likelihood is unsure; None with one network.
        risk_mean, risk_upper: ``[b, t, m, H, W]`` float32 with an ensemble: the risk
            images of the members' mean and of the upper bound (``kappa``), both from one
            pass of the members; ``risk`` is the one ``ScoreConfig.risk`` scores (the frame
            and trajectory values are its). None with one network.
    """

    risk: jax.Array
    viability: jax.Array
    likelihood: jax.Array
    prior: jax.Array
    reason: jax.Array
    category: jax.Array
    valid: jax.Array
    spread: jax.Array | None = None
    risk_mean: jax.Array | None = None
    risk_upper: jax.Array | None = None


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ScoreResult:
    """Scores of a batch.

    Attributes:
        frame_values: ``[b, t, m]`` frame risk statistic (EMPTY_RISK = 1 where no pixel is valid).
        frame_valid: ``[b, t, m]`` whether the frame had any valid pixel.
        trajectory_values: ``[b, m]`` trajectory risk (1 where no frame is valid).
        trajectory_valid: ``[b, m]``.
        ranking: ``[b, m]``: ``ranking[i, j]`` is the i-th safest rollout for held object j.
        images: :class:`RiskImages` when ``outputs="images"``, else None.
        frame_corrupt: ``[b, t, m]`` frames whose features held a non-finite value: invalid,
            at EMPTY_RISK, and counted in their trajectory (None where not computed).
    """

    frame_values: jax.Array
    frame_valid: jax.Array
    trajectory_values: jax.Array
    trajectory_valid: jax.Array
    ranking: jax.Array
    images: RiskImages | None = None
    frame_corrupt: jax.Array | None = None
