"""The prior learned from demonstrations: each pair's P(safe) updated by how close people came.

The risk LUT a language model gives (the *LLM table*) is common sense, not this
demonstrator's judgement. Calibration treats each pair's hazard h = 1 − P(safe) as
uncertain — its prior mean the LLM's value h₀, its prior standard deviation the stated
``strength`` (default 0.25: one grade) — and updates it with the demonstrations'
*closest approaches*: how near the demonstrator actually carried held object a past
scene object b (:class:`Approaches`, one per trajectory and central object, stored in
every trained bundle as ``approaches.csv``).

1. **What a distance says about a hazard.** Over the demonstrated pairs, the mean closest
   distance c is regressed on the LLM's hazard of the pair, c ≈ α + β·h₀ (least squares,
   one point per pair, refitted without the pairs far off the first fit: :func:`link`):
   where the LLM and the people agree on the whole, this is how far people stay from a
   pair of a given hazard. One approach then reads ĥ = (c − α)/β, with noise σ/β (σ: the spread of c
   between approaches of the same pair). If the distances do not grow with the hazard
   (β ≤ 1 cm per unit of hazard) the demonstrations cannot say anything about hazards and
   the table is kept as it is.
2. **Pairs demonstrated.** A pair's readings are pooled with its prior: the posterior mean
   moves h₀ by n/(n + n₀) of the way to the readings' mean, n₀ = (σ/β)²/strength² — the
   demonstrations the LLM's value is worth. Pairs demonstrated often follow the
   demonstrations; a pair seen once moves a little.
3. **Pairs never demonstrated move with their categories.** A person's disagreement with
   the LLM is mostly about *things* (it cares more about what breaks), so each shift is
   modelled as a category effect of the held object, one of the scene object and the
   pair's own remainder: shift(a, b) = u(a) + w(b) + e(a, b). The effects are fitted to the
   demonstrated pairs by ridge regression (each pair weighted by its readings' precision;
   the effects' prior standard deviation chosen by 5-fold cross-validation over the
   demonstrated pairs, 0 — no category effects — one of the choices), e(a, b) is the pair's
   own update of step 2 on what the effects leave, and every pair moves by u(a) + w(b). A
   category in no demonstrated pair takes the effects of the categories that look like it
   (a kernel over the object LUT's centroids, k = exp((cos − 1)/0.1), weighted by how many
   pairs each was in); a category no recording showed keeps its LLM values.

Support surfaces on the scene side and pairs the LLM table never rated are left alone.
The result is a function of the LLM table, the recordings' approaches and the object LUT
only: nothing of the demonstrator's own table reaches it.
"""

import csv
import io
import os
from collections.abc import Iterable
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from jaxrisk.core.prior import MISSING_PAIR, ObjectLUT, RiskLUT, category_index
from jaxrisk.prior.attributes import SUPPORT
from jaxrisk.readers.tables import read_rows

APPROACHES_FILE = "approaches.csv"
STRENGTH = 0.25  # prior standard deviation of a pair's hazard: one grade
EFFECTS = (0.0, 0.05, 0.1, 0.2, 0.4, 0.8)  # category effects' prior σ the cross-validation tries
LOOK_ALIKE = 0.1  # kernel width over features for categories in no demonstrated pair
MIN_SLOPE = 0.01  # m of closest approach per unit of hazard, below which nothing is learned
_COLUMNS = ("held", "scene", "closest_m", "recording")


@dataclass(frozen=True)
class Approaches:
    """Closest approaches of demonstrations: ``held``/``scene`` category names ``[n]``,
    ``closest`` ``[n]`` metres and the ``recording`` index ``[n]`` of each."""

    held: np.ndarray
    scene: np.ndarray
    closest: np.ndarray
    recording: np.ndarray

    def __len__(self) -> int:
        return len(self.closest)

    def __add__(self, other: "Approaches") -> "Approaches":
        return Approaches(*(np.concatenate([getattr(self, f), getattr(other, f)]) for f in _FIELDS))


_FIELDS = ("held", "scene", "closest", "recording")


def approaches_from_records(records: Iterable) -> Approaches:
    """The closest approach of every trajectory record with measured distances (support
    surfaces and objects never seen beside the held one carry none)."""
    rows = [
        (r.held_category, r.scene_category, float(np.nanmin(r.distances)), r.recording)
        for r in records
        if r.cdf is not None and np.isfinite(r.distances).any()
    ]
    if not rows:
        return Approaches(np.array([], str), np.array([], str), np.zeros(0), np.zeros(0, int))
    held, scene, closest, rec = zip(*rows, strict=True)
    return Approaches(np.array(held), np.array(scene), np.array(closest), np.array(rec))


def approaches_csv(approaches: Approaches) -> str:
    """``approaches.csv``: one row per approach (millimetre precision)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(_COLUMNS)
    for a, b, c, r in zip(*(getattr(approaches, f) for f in _FIELDS), strict=True):
        w.writerow([a, b, f"{c:.4f}", int(r)])
    return out.getvalue()


def read_approaches(path: str | os.PathLike) -> Approaches | None:
    """A bundle's approaches (None: the bundle has no ``approaches.csv``); ``path`` is the
    bundle directory or the file."""
    path = os.fspath(path)
    if os.path.isdir(path):
        path = os.path.join(path, APPROACHES_FILE)
    if not os.path.exists(path):
        return None
    held, scene, closest, rec = [], [], [], []
    for line, row in read_rows(path, _COLUMNS):
        try:
            c, r = float(row["closest_m"]), int(row["recording"])
        except (TypeError, ValueError):
            raise ValueError(f"{path}, row {line}: closest_m, recording: numbers") from None
        if not np.isfinite(c) or c < 0:
            raise ValueError(f"{path}, row {line}: closest_m must be ≥ 0 metres, got {c}")
        held.append(row["held"]), scene.append(row["scene"]), closest.append(c), rec.append(r)
    return Approaches(np.array(held, str), np.array(scene, str), np.array(closest), np.array(rec))


@dataclass(frozen=True)
class Calibration:
    """What calibration did: the link, the prior's weight, the category effects and, per
    demonstrated pair, the evidence.

    Attributes:
        table: the calibrated risk LUT.
        llm: the LLM table it started from.
        learned: False when the demonstrations could not be read as hazards (``note`` says
            why); the table is then the LLM's.
        slope, intercept, spread: the link c ≈ intercept + slope·h₀ (m) and σ (m).
        prior_weight: n₀, the demonstrations the LLM's value of a pair is worth.
        effect_sd: the category effects' prior σ chosen (0: none); ``effects``: the
            cross-validation error of each σ tried.
        pairs: per demonstrated pair ``(held, scene, n, mean closest m, reading ĥ,
            LLM h₀, calibrated h)``.
    """

    table: RiskLUT
    llm: RiskLUT
    learned: bool
    note: str
    strength: float
    slope: float = 0.0
    intercept: float = 0.0
    spread: float = 0.0
    prior_weight: float = 0.0
    effect_sd: float = 0.0
    effects: tuple[tuple[float, float], ...] = ()
    pairs: tuple[tuple[str, str, int, float, float, float, float], ...] = ()

    def record(self) -> dict:
        """The provenance a bundle stores in its training record."""
        changed = np.abs(
            np.asarray(self.table.p_safe, np.float64) - np.asarray(self.llm.p_safe, np.float64)
        )
        return dict(
            method="closest approaches, Gaussian update per pair",
            learned=self.learned,
            note=self.note,
            strength=self.strength,
            link_intercept_m=self.intercept,
            link_slope_m=self.slope,
            spread_m=self.spread,
            prior_weight=self.prior_weight,
            method_effects="category effects by ridge regression, look-alikes by features",
            effect_sd=self.effect_sd,
            cross_validation={f"{w:g}": e for w, e in self.effects},
            pairs_demonstrated=len(self.pairs),
            approaches=int(sum(p[2] for p in self.pairs)),
            pairs_changed=int(np.sum(changed > 1e-3)),
            largest_change=float(changed.max()) if changed.size else 0.0,
        )


def category_features(lut: ObjectLUT) -> tuple[np.ndarray, np.ndarray]:
    """Unit mean centroid per category ``[q, c]`` and which categories have one ``[q]``."""
    cents, cat = np.asarray(lut.centroids, np.float64), np.asarray(lut.category)
    q = len(lut.names)
    sums = np.zeros((q, cents.shape[1]))
    np.add.at(sums, cat, cents)
    norm = np.linalg.norm(sums, axis=1, keepdims=True)
    seen = norm[:, 0] > 0
    return np.where(seen[:, None], sums / np.where(norm > 0, norm, 1.0), 0.0), seen


def _pooled(approaches: Approaches, names) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """Per demonstrated ordered pair: ``(index [P, 2], n [P], mean closest [P])`` and the
    pair of every approach ``[n]``."""
    index = {}
    ids = np.array(
        [
            (index.setdefault(a.lower(), category_index(names, a)),
             index.setdefault(b.lower(), category_index(names, b)))
            for a, b in zip(approaches.held, approaches.scene, strict=True)
        ],
        np.int64,
    ).reshape(-1, 2)  # fmt: skip
    pairs, which = np.unique(ids, axis=0, return_inverse=True)
    which = which.reshape(-1)
    n = np.bincount(which, minlength=len(pairs)).astype(np.float64)
    mean = np.bincount(which, approaches.closest, minlength=len(pairs)) / n
    return pairs, n, mean, which


def link(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """``(slope, intercept)`` of y ≈ intercept + slope·x over demonstrated pairs (one point
    each, so a pair demonstrated often does not pull the link), refitted once without the
    pairs more than 3 robust standard deviations (1.4826·MAD) off the first fit — the pairs
    where people and the LLM disagree most, which the link must not follow."""
    slope, intercept = np.polyfit(x, y, 1)
    residual = y - (intercept + slope * x)
    scale = 1.4826 * np.median(np.abs(residual - np.median(residual)))
    keep = np.abs(residual) <= 3.0 * scale if scale > 0 else np.ones(len(x), bool)
    if keep.sum() >= 3 and np.ptp(x[keep]) > 0:
        slope, intercept = np.polyfit(x[keep], y[keep], 1)
    return float(slope), float(intercept)


def _effects(pairs: np.ndarray, shift, precision, sd: float, q: int) -> np.ndarray:
    """Category effects ``[2, q]`` (held u, scene w) by ridge regression of ``shift`` on
    the pairs' two one-hot categories, weighted by ``precision``, prior σ ``sd`` (0: none)."""
    if sd == 0.0 or len(pairs) == 0:
        return np.zeros((2, q))
    x = np.zeros((len(pairs), 2 * q))
    rows = np.arange(len(pairs))
    x[rows, pairs[:, 0]] = 1.0
    x[rows, q + pairs[:, 1]] = 1.0
    gram = x.T @ (precision[:, None] * x) + np.eye(2 * q) / sd**2
    return np.linalg.solve(gram, x.T @ (precision * shift)).reshape(2, q)


def _cross_validate(pairs, shift, precision, sd: float, q: int, folds=5, seed=0) -> float:
    """Precision-weighted squared error of held-out pairs' shifts predicted by the category
    effects fitted to the rest."""
    fold = np.random.default_rng(seed).permutation(len(pairs)) % folds
    err, total = 0.0, 0.0
    for k in range(folds):
        test, train = fold == k, fold != k
        if not test.any() or not train.any():
            continue
        u = _effects(pairs[train], shift[train], precision[train], sd, q)
        pred = u[0, pairs[test, 0]] + u[1, pairs[test, 1]]
        err += float(np.sum(precision[test] * (shift[test] - pred) ** 2))
        total += float(np.sum(precision[test]))
    return err / max(total, 1e-12)


def _look_alikes(effects: np.ndarray, counts: np.ndarray, features, seen) -> np.ndarray:
    """Effects for categories in no demonstrated pair (``counts`` 0) from the ones that
    look like them: a kernel over features weighted by each category's pair count."""
    out = effects.copy()
    empty = np.flatnonzero((counts == 0) & seen)
    have = np.flatnonzero(counts > 0)
    if len(empty) == 0 or len(have) == 0:
        return out
    k = np.exp((features[empty] @ features[have].T - 1.0) / LOOK_ALIKE) * counts[have]
    out[empty] = (k @ effects[have]) / (1.0 + k.sum(1))
    return out


def calibrate_prior(
    llm: RiskLUT,
    approaches: Approaches,
    object_lut: ObjectLUT,
    *,
    strength: float = STRENGTH,
    effects: tuple[float, ...] = EFFECTS,
    seed: int = 0,
) -> Calibration:
    """The LLM table updated by the demonstrations' closest approaches (module docstring).

    Args:
        llm: the risk LUT to start from (its names are the object LUT's).
        approaches: the demonstrations' closest approaches (:func:`read_approaches`).
        object_lut: the bundle's object LUT (its centroids: the categories' features).
        strength: the prior standard deviation of a pair's hazard (> 0).
        effects: the category effects' prior σ the cross-validation chooses from (0
            included: no category effects, only demonstrated pairs move).
        seed: the cross-validation folds.

    Raises:
        ValueError: a bad strength or effect σ, tables over different categories, an
            approach naming a category the table does not have.
    """
    if not (isinstance(strength, int | float) and np.isfinite(strength) and strength > 0):
        raise ValueError(f"strength must be a number > 0 (hazard units), got {strength!r}")
    if not effects or any(not (np.isfinite(w) and w >= 0) for w in effects):
        raise ValueError(f"effects must be numbers ≥ 0, got {effects!r}")
    if llm.names != object_lut.names:
        raise ValueError("the risk LUT and the object LUT must name the same categories")
    keep = lambda note: Calibration(llm, llm, False, note, float(strength))  # noqa: E731
    if len(approaches) < 10:
        return keep(f"{len(approaches)} approaches: too few to learn from (10 or more)")
    names = llm.names
    h0 = 1.0 - np.asarray(llm.p_safe, np.float64)
    rated = np.asarray(llm.reason) != MISSING_PAIR
    pairs, n, mean, which = _pooled(approaches, names)
    ok = rated[pairs[:, 0], pairs[:, 1]]
    if not ok.all():  # approaches of pairs the LLM never rated inform nothing
        keep_rows = ok[which]
        approaches = Approaches(*(getattr(approaches, f)[keep_rows] for f in _FIELDS))
        if len(approaches) < 10:
            return keep("too few approaches of pairs the table rates (10 or more)")
        pairs, n, mean, which = _pooled(approaches, names)
    c = np.asarray(approaches.closest, np.float64)
    x = h0[pairs[:, 0], pairs[:, 1]]
    if np.ptp(x) <= 0:
        return keep("every demonstrated pair has the same LLM hazard: no link to learn")
    slope, intercept = link(x, mean)
    if slope <= MIN_SLOPE:
        return keep(
            f"the closest approaches do not grow with the LLM's hazard (slope {slope:.4f} m "
            f"per unit ≤ {MIN_SLOPE}): the demonstrations say nothing about hazards"
        )
    within = c - mean[which]
    repeated = n[which] > 1
    dof = float(np.sum(repeated)) - float(np.sum(n > 1))
    if dof >= 5:
        spread = float(np.sqrt(np.sum(within[repeated] ** 2) / dof))
    else:  # no pair repeated enough: the spread around the link
        spread = float(np.std(c - (intercept + slope * x[which])))
    spread = max(spread, 1e-3)
    n0 = (spread / slope) ** 2 / float(strength) ** 2
    reading = (mean - intercept) / slope
    shift = reading - h0[pairs[:, 0], pairs[:, 1]]
    features, seen = category_features(object_lut)
    q = len(names)
    precision = 1.0 / (float(strength) ** 2 + (spread / slope) ** 2 / n)
    errors = tuple(
        (float(sd), _cross_validate(pairs, shift, precision, float(sd), q, seed=seed))
        for sd in effects
    )
    effect_sd = min(errors, key=lambda e: (e[1], e[0]))[0]
    u = _effects(pairs, shift, precision, effect_sd, q)
    u = np.stack(
        [
            _look_alikes(u[side], np.bincount(pairs[:, side], minlength=q), features, seen)
            for side in (0, 1)
        ]
    )
    moved = np.where(np.outer(seen, seen), u[0][:, None] + u[1][None, :], 0.0)
    rest = shift - u[0, pairs[:, 0]] - u[1, pairs[:, 1]]
    moved[pairs[:, 0], pairs[:, 1]] += n / (n + n0) * rest  # the pair's own update
    support = np.array([name.lower() in SUPPORT for name in names])
    moved[:, support] = 0.0  # support surfaces on the scene side: left alone
    moved[~rated] = 0.0
    h = np.clip(h0 + moved, 0.0, 1.0)
    table = RiskLUT(
        jnp.asarray((1.0 - h).astype(np.float32)),
        llm.reason,
        llm.names,
        llm.reasons,
        llm.palette,
    )
    hp = h[pairs[:, 0], pairs[:, 1]]
    evidence = tuple(
        (names[i], names[j], int(k), float(m), float(r), float(h0[i, j]), float(v))
        for (i, j), k, m, r, v in zip(pairs, n, mean, reading, hp, strict=True)
    )
    note = (
        f"{len(approaches)} approaches of {len(pairs)} pairs; link c = {intercept:.3f} + "
        f"{slope:.3f}·h m, σ {spread:.3f} m; the LLM's value worth {n0:.1f} approaches; "
        f"category effects σ {effect_sd:g}"
    )
    return Calibration(
        table, llm, True, note, float(strength), float(slope), float(intercept), spread,
        float(n0), float(effect_sd), errors, evidence,
    )  # fmt: skip


CALIBRATION_FILE = "prior_calibration.npz"


def calibration_npz(calibration: Calibration) -> bytes:
    """``prior_calibration.npz``: the LLM table it started from and the per-pair evidence."""
    ev = calibration.pairs
    arrays = dict(
        llm_p_safe=np.asarray(calibration.llm.p_safe, np.float32),
        held=np.array([p[0] for p in ev], str),
        scene=np.array([p[1] for p in ev], str),
        approaches=np.array([p[2] for p in ev], np.int64),
        closest_m=np.array([p[3] for p in ev], np.float64),
        reading=np.array([p[4] for p in ev], np.float64),
        llm_hazard=np.array([p[5] for p in ev], np.float64),
        hazard=np.array([p[6] for p in ev], np.float64),
    )
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def read_calibration(bundle_path: str | os.PathLike) -> dict[str, np.ndarray] | None:
    """A calibrated bundle's ``prior_calibration.npz`` as arrays (None: not calibrated)."""
    path = os.path.join(os.fspath(bundle_path), CALIBRATION_FILE)
    if not os.path.exists(path):
        return None
    try:
        with np.load(path, allow_pickle=False) as f:
            return {k: f[k] for k in f.files}
    except (OSError, ValueError) as err:
        raise ValueError(f"{path}: not a jaxrisk prior calibration ({err})") from err


def llm_table(bundle, calibration: dict[str, np.ndarray] | None) -> RiskLUT:
    """The table a bundle's prior started from: its own, or the LLM's before calibration."""
    if calibration is None:
        return bundle.risk_lut
    lut = bundle.risk_lut
    return RiskLUT(
        jnp.asarray(calibration["llm_p_safe"]), lut.reason, lut.names, lut.reasons, lut.palette
    )


def prior_outputs(
    llm: RiskLUT, approaches: Approaches, object_lut: ObjectLUT, calibrate: bool, seed: int = 0
) -> tuple[RiskLUT, dict[str, str | bytes], Calibration | None]:
    """What a trained bundle stores of its prior: the table it scores with (calibrated or
    the LLM's), its files (``approaches.csv`` always; ``prior_calibration.npz`` when
    calibrated) and the calibration (None: not asked for)."""
    files: dict[str, str | bytes] = {APPROACHES_FILE: approaches_csv(approaches)}
    if not calibrate:
        return llm, files, None
    calibration = calibrate_prior(llm, approaches, object_lut, seed=seed)
    if calibration.learned:
        files[CALIBRATION_FILE] = calibration_npz(calibration)
    return calibration.table, files, calibration


def bundle_priors(bundle, path: str | os.PathLike | None) -> tuple[RiskLUT, RiskLUT | None, str]:
    """A bundle's two tables: ``(the LLM's, the calibrated one or None, how)``. A
    calibrated bundle scores with the calibrated table and keeps the LLM's in
    ``prior_calibration.npz``; an uncalibrated one with its ``approaches.csv`` is
    calibrated here (the same function of its files); without either, no calibrated
    table."""
    if path is not None and (stored := read_calibration(path)) is not None:
        return llm_table(bundle, stored), bundle.risk_lut, "calibrated when it was trained"
    approaches = read_approaches(path) if path is not None else None
    if approaches is None:
        return bundle.risk_lut, None, "no approaches.csv: nothing to calibrate with"
    calibration = calibrate_prior(bundle.risk_lut, approaches, bundle.object_lut)
    if not calibration.learned:
        return bundle.risk_lut, None, calibration.note
    return bundle.risk_lut, calibration.table, "calibrated from its approaches.csv"
