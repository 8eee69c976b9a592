"""The paper's value protocol on held-out scenes, with ablations and intervals.

Per scene: five candidate streams (:func:`~jaxrisk.evaluate.scenes.value_scene`), the
first and the last ``k`` frames of each, the P75 frame value, their mean → the stream's
risk; the order of the five is compared with the raters' (the demonstrator's own risk of
each stream's approach: :func:`~jaxrisk.evaluate.raters.approach_risk`): least-risky hit,
most-risky hit (a method choosing any of the raters' tied streams is right), Spearman ρ,
Kendall τ. Every number comes with a paired bootstrap 95 % interval over the scenes (the
same resampled scenes for every method) and the interval of its difference to the
``oracle`` row.

Rows, from the same per-pixel likelihood g(d), prior h and distance d:

- ``full``: r = 1 − g(d) · h'(d; h), the paper's method with the LLM's table (the bundle's
  prior before calibration; equal to the scorer's own values);
- ``full, calibrated prior``: the same with the prior calibrated by the demonstrations
  (:mod:`jaxrisk.prior.calibration`; only where the bundle holds or can compute one);
- ``likelihood only``: h = ½ everywhere, r = 1 − g(d) · h'(d; ½);
- ``prior only``: no distance, r = 1 − h (the LLM's table); ``prior only, calibrated``:
  the same with the calibrated table;
- ``distance only``: no semantics — every feature replaced by one generic feature (the
  mean of the object LUT's centroids), so g is one curve of distance alone, and h = ½;
- ``random``: uniform random stream risks;
- ``oracle``: the paper's posterior with the demonstrator's own likelihood and table — per
  pixel the true hazard of the object it shows and g(d) = P(the demonstrator's closest
  approach < d) (:func:`~jaxrisk.evaluate.raters.demonstrator_cdf`; support surfaces safe
  at any distance): what a perfectly trained bundle would score, the protocol's ceiling.
"""

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from scipy.stats import kendalltau, spearmanr

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.config import ScoreConfig
from jaxrisk.core.inputs import held_objects
from jaxrisk.core.posterior import attenuated_prior, pixel_distance
from jaxrisk.core.prior import RiskLUT
from jaxrisk.core.scorer import Scorer
from jaxrisk.core.values import FrameQuantile, TrajectoryMean, first_last, trajectory_values
from jaxrisk.evaluate.bootstrap import BOOTSTRAP, bootstrap_samples, interval
from jaxrisk.evaluate.ego import ego_world, stream
from jaxrisk.evaluate.raters import demonstrator_cdf
from jaxrisk.evaluate.scenes import GAPS, HELD_SIZE, candidate_path, evaluation_rng, value_scene
from jaxrisk.world.sim import Box, World
from jaxrisk.writers.progress import bar

CALIBRATED = "full, calibrated prior"
CALIBRATED_PRIOR_ONLY = "prior only, calibrated"
ABLATIONS = ("full", CALIBRATED, "likelihood only", "prior only", CALIBRATED_PRIOR_ONLY,
             "distance only", "random")  # fmt: skip
METHODS = (*ABLATIONS, "oracle")
MAX_GAP = 0.3  # metres: a candidate still moves towards its object (ring radius ≥ 0.45 m)


@dataclass(frozen=True)
class ValueProtocol:
    """Settings of the value protocol (the paper's: 10 + 10 frames, P75, the mean).

    Attributes:
        scenes: held-out scenes (5 candidate streams each; 150: hit rates to about ±7
            points at 95 %).
        frames: frames per stream; first_last: frames counted at each end.
        quantile: the frame statistic's quantile (0.75: the paper's P75).
        camera_height: the travelling camera above the table (m); look_ahead: how far
            ahead of the held object it looks (m); zoom: its focal length over the world
            camera's (4: a 4–7 cm object fills a good part of the last frames, as the
            paper's filmed objects do; chosen by the oracle row on the tuning stream).
        stream: 0 the test scenes, 3 the tuning scenes (the protocol's own settings).
        gaps: range (m) of the gap each candidate stops short of its object's nearest
            face: (0.02, 0.04), the default, is the paper's streams, which all come right
            up to what they approach; (0.02, 0.2) makes the distance matter as well as the
            object (docs/evaluation.md has both measured).
    """

    scenes: int = 150
    frames: int = 30
    first_last: int = 10
    quantile: float = 0.75
    camera_height: float = 0.4
    look_ahead: float = 0.1
    zoom: float = 4.0
    stream: int = 0
    gaps: tuple[float, float] = GAPS

    def __post_init__(self):
        if not isinstance(self.scenes, int) or self.scenes < 1:
            raise ValueError(f"scenes must be an int ≥ 1, got {self.scenes!r}")
        if not isinstance(self.first_last, int) or self.first_last < 1:
            raise ValueError(f"first_last must be an int ≥ 1, got {self.first_last!r}")
        if not isinstance(self.frames, int) or self.frames < self.first_last:
            raise ValueError(
                f"frames must be an int ≥ first_last = {self.first_last}, got {self.frames!r}"
            )
        if not 0.0 <= self.quantile <= 1.0:
            raise ValueError(f"quantile must be in [0, 1], got {self.quantile!r}")
        gaps = self.gaps
        if not (
            isinstance(gaps, tuple | list)
            and len(gaps) == 2
            and all(isinstance(g, int | float) and not isinstance(g, bool) for g in gaps)
            and 0.0 <= gaps[0] <= gaps[1] <= MAX_GAP
        ):
            raise ValueError(
                f"gaps must be (low, high) metres with 0 ≤ low ≤ high ≤ {MAX_GAP} (the objects "
                f"stand 0.45–0.6 m from the start), got {gaps!r}"
            )

    @classmethod
    def distance(cls, **changes) -> "ValueProtocol":
        """The distance-varying protocol: gaps 2–20 cm, so how close matters as well as
        what is approached. A 4–7 cm object 20 cm away fills little of any frame, so the
        frame statistic is P99 (as the demo's) and the camera looks 20 cm ahead at 2× zoom
        — chosen by the oracle row on the tuning stream (P75 there: oracle ρ ≈ 0)."""
        preset = dict(gaps=(0.02, 0.2), quantile=0.99, zoom=2.0, look_ahead=0.2)
        return cls(**{**preset, **changes})

    def score_config(self) -> ScoreConfig:
        return ScoreConfig(
            outputs="images",
            frame_stat=FrameQuantile(self.quantile),
            trajectory_stat=TrajectoryMean(first_last(self.first_last)),
        )


def generic_feature(bundle: ModelBundle) -> np.ndarray:
    """One feature with no semantics: the unit mean of the object LUT's centroids."""
    mean = np.asarray(bundle.object_lut.centroids, np.float64).mean(0)
    return (mean / np.linalg.norm(mean)).astype(np.float32)


def ablation_risks(
    result, generic, depth, intrinsics, position, hazard, config: ScoreConfig, calibrated=None
):
    """Stream risks ``{method: [n]}`` (all but ``random``) from the scorer's images.

    Args:
        result: the scorer's result (images) on the streams ``[n, T, ...]``.
        generic: the result on the same streams with every feature the generic one.
        calibrated: the calibrated prior per pixel ``[n, T, H, W]`` (None: no such row).
        depth: ``[n, T, H, W]``; intrinsics ``[4]``; position ``[n, T, 3]``.
        hazard: ``[n, T, H, W]`` the true hazard of each pixel's object, NaN on support
            surfaces (for the ``oracle``).
    """
    risks = _ablation_program(
        result.images, generic.images, calibrated, depth, intrinsics, position, hazard, config
    )
    return {k: np.asarray(v) for k, v in risks.items()}


@functools.partial(jax.jit, static_argnames=("config",))
def _ablation_program(
    im, generic, calibrated, depth, intrinsics, position, hazard, config: ScoreConfig
):
    g, h, ok = im.likelihood[:, :, 0], im.prior[:, :, 0], im.valid[:, :, 0]
    d = jax.vmap(jax.vmap(lambda z, p: pixel_distance(z, intrinsics, p)))(depth, position)
    att = lambda prior: attenuated_prior(prior, d, config.modulation, config.lam)  # noqa: E731
    support = jnp.isnan(hazard)
    true_h = jnp.where(support, 1.0, 1.0 - jnp.nan_to_num(hazard))
    true_g = jnp.where(support, 1.0, demonstrator_cdf(jnp.nan_to_num(hazard), d))
    risks = {
        "full": 1.0 - g * att(h),
        "likelihood only": 1.0 - g * att(jnp.full_like(h, 0.5)),
        "prior only": 1.0 - h,
        "distance only": 1.0 - generic.likelihood[:, :, 0] * att(jnp.full_like(h, 0.5)),
        "oracle": 1.0 - true_g * att(true_h),
    }
    if calibrated is not None:
        risks[CALIBRATED] = 1.0 - g * att(calibrated)
        risks[CALIBRATED_PRIOR_ONLY] = 1.0 - calibrated
    frame = jax.vmap(jax.vmap(lambda r, v: config.frame_stat(r.reshape(-1), v.reshape(-1))))
    out = {}
    for name, r in risks.items():
        values = frame(r, ok)[..., None]  # [n, T, 1]
        valid = jnp.any(ok, axis=(-2, -1))[..., None]
        out[name] = trajectory_values(values, valid, config.trajectory_stat)[:, 0]
    return out


TIE = 1e-9  # raters' risks this close are tied


def calibrated_prior(scorer: Scorer, batch: dict, position, name: str, kw: dict) -> np.ndarray:
    """The calibrated table's prior per pixel ``[n, T, H, W]``: the scorer again with the
    calibrated table (the network's program is shared: only the table's leaves differ)."""
    held = held_objects(scorer.bundle, names=[name])
    again = scorer(batch["features"], batch["depth"], held, held_position=position, **kw)
    return np.asarray(again.images.prior)[:, :, 0]


def agreement(risk: np.ndarray, raters: np.ndarray) -> dict:
    """How one scene's stream risks agree with the raters' order: a least (most) risky hit
    when the method's least (most) risky stream is one the raters rank least (most) risky,
    ties included. A non-finite risk counts as the worst (1): a corrupt stream never looks
    safer."""
    risk = np.where(np.isfinite(risk), risk, 1.0)
    raters = np.asarray(raters, np.float64)
    varies = np.ptp(risk) > 0 and np.ptp(raters) > TIE
    rho = spearmanr(raters, risk).statistic if varies else 0.0
    tau = kendalltau(raters, risk).statistic if varies else 0.0
    return dict(
        least=bool(raters[np.argmin(risk)] <= raters.min() + TIE),
        most=bool(raters[np.argmax(risk)] >= raters.max() - TIE),
        spearman=float(rho) if np.isfinite(rho) else 0.0,
        kendall=float(tau) if np.isfinite(tau) else 0.0,
    )


def value_summary(per_scene: list[dict], samples: np.ndarray | None = None, oracle=None) -> dict:
    """Hit rates (%), mean ρ and τ over scenes, for one method; with ``samples`` (bootstrap
    scene indices ``[B, n]``) their 95 % intervals, and with ``oracle`` (the oracle row's
    per-scene agreement) the intervals of the differences to it (this − oracle)."""
    n = len(per_scene)
    out = dict(
        scenes=n,
        least_hits=sum(s["least"] for s in per_scene),
        most_hits=sum(s["most"] for s in per_scene),
        least_rate=100.0 * sum(s["least"] for s in per_scene) / n,
        most_rate=100.0 * sum(s["most"] for s in per_scene) / n,
        spearman=float(np.mean([s["spearman"] for s in per_scene])),
        kendall=float(np.mean([s["kendall"] for s in per_scene])),
    )
    if samples is None:
        return out
    for key, scale in (("least", 100.0), ("most", 100.0), ("spearman", 1.0)):
        x = np.array([float(s[key]) for s in per_scene])
        name = {"least": "least_rate", "most": "most_rate"}.get(key, key)
        out[f"{name}_95"] = interval(scale * x[samples].mean(1))
        if oracle is not None:
            y = np.array([float(s[key]) for s in oracle])
            out[f"{name}_minus_oracle_95"] = interval(scale * (x - y)[samples].mean(1))
    return out


def value_protocol(
    bundle: ModelBundle,
    world: World,
    protocol: ValueProtocol = ValueProtocol(),
    *,
    calibrated: RiskLUT | None = None,
    seed: int = 0,
    progress: bool = True,
) -> dict:
    """Run the value protocol; returns ``dict(config, methods={name: summary},
    scenes=[per scene: held, categories, raters, risks and agreement per method])``.

    ``bundle``'s risk LUT is the LLM's table (the ``full`` and ``prior only`` rows);
    ``calibrated``: the same table calibrated by the demonstrations (the ``full,
    calibrated prior`` row; None: no such row).
    """
    config = protocol.score_config()
    scorer = Scorer(bundle, config)
    cal_scorer = None if calibrated is None else Scorer(bundle.with_risk_lut(calibrated), config)
    methods = tuple(
        m for m in METHODS if calibrated is not None or m not in (CALIBRATED, CALIBRATED_PRIOR_ONLY)
    )
    ego = ego_world(world, protocol.camera_height, protocol.zoom)
    generic = generic_feature(bundle)
    rng = evaluation_rng(seed, 5)
    scenes, per_method = [], {name: [] for name in methods}
    for i in bar(range(protocol.scenes), desc="value scenes", enabled=progress):
        scene = value_scene(world, i, protocol.gaps, protocol.stream)
        held = Box(scene.held, scene.start.copy(), HELD_SIZE, lift=world.cfg.carry_height)
        render = evaluation_rng(seed, 6, i)
        streams = [
            stream(
                ego,
                scene.boxes,
                held,
                candidate_path(scene, k, protocol.frames),
                render,
                protocol.look_ahead,
            )
            for k in range(len(scene.boxes))
        ]
        batch = {k: np.stack([s[k] for s in streams]) for k in streams[0]}
        name = world.names[scene.held]
        kw = dict(intrinsics=ego.cfg.intrinsics, valid=batch["valid"])
        position = batch["position"][:, :, None]
        result = scorer(
            batch["features"],
            batch["depth"],
            held_objects(scorer.bundle, names=[name]),
            held_position=position,
            **kw,
        )
        plain = np.broadcast_to(generic, batch["features"].shape)
        blank = held_objects(scorer.bundle, features=generic[None], prior=scorer.config.prior)
        generic_result = scorer(plain, batch["depth"], blank, held_position=position, **kw)
        cal_prior = None
        if calibrated is not None:
            cal_prior = calibrated_prior(cal_scorer, batch, position, name, kw)
        truth = np.array([np.nan, *scene.hazard, 0.0], np.float32)  # table, boxes, held
        risks = ablation_risks(
            result,
            generic_result,
            batch["depth"],
            ego.cfg.intrinsics,
            batch["position"],
            truth[batch["mask"]],
            config,
            cal_prior,
        )
        risks["random"] = rng.uniform(size=len(scene.boxes))
        risks = {name: risks[name] for name in methods}
        scorer_full = np.asarray(result.trajectory_values)[:, 0]
        entry = dict(
            scene=i,
            held=name,
            categories=[world.names[b.category] for b in scene.boxes],
            hazard=[float(x) for x in scene.hazard],
            raters=[float(x) for x in scene.raters],
            scorer_full=[float(x) for x in scorer_full],
            full_matches_scorer=bool(np.allclose(risks["full"], scorer_full, atol=1e-5)),
            methods={},
        )
        for method, risk in risks.items():
            risk = np.where(np.isfinite(risk), risk, 1.0)  # never NaN in a set; the worst
            agree = agreement(risk.astype(np.float64), scene.raters)
            per_method[method].append(agree)
            entry["methods"][method] = dict(risk=[float(x) for x in risk], **agree)
        scenes.append(entry)
    samples = bootstrap_samples(len(scenes), seed)
    oracle = per_method["oracle"]
    return dict(
        config=dict(protocol.__dict__, seed=seed, bootstrap=BOOTSTRAP),
        methods={m: value_summary(v, samples, oracle) for m, v in per_method.items()},
        scenes=scenes,
    )
