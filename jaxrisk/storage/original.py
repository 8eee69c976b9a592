"""The original authors' complete model — likelihood checkpoint + ``lut_model/`` — as a bundle.

Their ``lut_model/`` directory (``LookupRiskModel.save``):

- ``object_lut/prototypes.npy [N, c]``, ``proto_obj_ids.npy [N]`` (K = 32 per category in
  their builds), ``name2id.json`` (their ids are the sorted names); a faiss index we skip;
- ``pair_lut/name2id.json``, ``meta.json`` (``symmetric``, ``conflict_policy``,
  ``reasons``, ``reason_palette``: name → RGB) and ``pair_lut.json``: ``"a_id,b_id"`` →
  ``{"risk", "reason"}`` where **a is the scene object and b the held one** and ``risk`` is
  already P(safe) = (rating − 1) / 4;
- ``config.json``: ``tau`` (open-set threshold) and ``temperature``.

Conventions kept: ids → names through ``name2id.json`` (matched case-sensitively; a pair
naming an id the object LUT lacks is skipped and counted), the pair table as written (their
scorer looks up (scene, held) only, so with ``symmetric`` the build already wrote both
orders), τ and temperature from ``config.json``, their reason colours for legends.
One bug not copied: their scorer treats any P(safe) of exactly 0.5 as a missing pair and
drops the reason of rating-3 pairs; here a rated pair keeps its reason, and a pair never
rated has reason id ``MISSING_PAIR`` (−2), distinct from ``NO_REASON`` (−1).
"""

import os

import numpy as np

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.prior import MISSING_PAIR, NEUTRAL, NO_REASON, ObjectLUT, PriorConfig, RiskLUT
from jaxrisk.readers.arrays import load_npy
from jaxrisk.readers.tables import read_json


def _lut_json(path: str):
    if not os.path.isfile(path):
        raise FileNotFoundError(f"lut_model: missing {path}")
    return read_json(path)


def _names(name2id, where: str) -> list[str]:
    if not isinstance(name2id, dict) or not name2id:
        raise ValueError(f"{where}: expected a non-empty {{name: id}} object")
    ids = sorted(name2id.values())
    if ids != list(range(len(ids))):
        raise ValueError(f"{where}: ids must be 0…{len(ids) - 1} once each, got {ids[:8]}…")
    return [name for name, _ in sorted(name2id.items(), key=lambda kv: kv[1])]


def read_object_lut(folder: str) -> ObjectLUT:
    """``object_lut/`` → :class:`ObjectLUT` (prototypes unit-normalised)."""
    names = _names(_lut_json(os.path.join(folder, "name2id.json")), f"{folder}/name2id.json")
    protos = load_npy(os.path.join(folder, "prototypes.npy"))
    ids = load_npy(os.path.join(folder, "proto_obj_ids.npy"))
    if protos.ndim != 2 or ids.shape != protos.shape[:1]:
        raise ValueError(
            f"{folder}: prototypes {protos.shape} and proto_obj_ids {ids.shape} do not match "
            "([N, c] and [N])"
        )
    if not np.all(np.isfinite(protos)):
        raise ValueError(f"{folder}/prototypes.npy has non-finite values")
    return ObjectLUT.create(protos.astype(np.float32), ids.astype(np.int64), names)


def read_pair_lut(folder: str, names: list[str]) -> tuple[RiskLUT, dict]:
    """``pair_lut/`` → :class:`RiskLUT` over ``names`` (row = held, column = scene) and a
    report (``pairs``, ``skipped``, ``symmetric``, ``conflict_policy``)."""
    their = _names(_lut_json(os.path.join(folder, "name2id.json")), f"{folder}/name2id.json")
    meta_path = os.path.join(folder, "meta.json")
    meta = _lut_json(meta_path) if os.path.isfile(meta_path) else {}
    table = _lut_json(os.path.join(folder, "pair_lut.json"))
    index = {n: i for i, n in enumerate(names)}
    reasons = [str(r) for r in meta.get("reasons", [])]
    q = len(names)
    p_safe = np.full((q, q), NEUTRAL, np.float32)
    reason = np.full((q, q), MISSING_PAIR, np.int32)
    skipped = 0
    for key, entry in table.items():
        try:
            a, b = (int(x) for x in key.split(","))
            risk = float(entry["risk"])
        except (ValueError, TypeError, KeyError) as err:
            raise ValueError(f"{folder}/pair_lut.json: entry {key!r}: {entry!r} ({err})") from err
        if not 0.0 <= risk <= 1.0:
            raise ValueError(f"{folder}/pair_lut.json: {key!r} has risk {risk} outside [0, 1]")
        if not (0 <= a < len(their) and 0 <= b < len(their)):
            raise ValueError(f"{folder}/pair_lut.json: {key!r} names an id not in name2id.json")
        scene, held = index.get(their[a]), index.get(their[b])
        if scene is None or held is None:
            skipped += 1
            continue
        why = str(entry.get("reason") or "").strip()
        if why and why not in reasons:
            reasons.append(why)
        p_safe[held, scene] = risk
        reason[held, scene] = reasons.index(why) if why else NO_REASON
    colours = meta.get("reason_palette") or {}
    generated = RiskLUT(p_safe, reason, tuple(names), tuple(reasons)).colours()
    palette = tuple(
        tuple(int(c) for c in colours[r][:3]) if r in colours else generated[i]
        for i, r in enumerate(reasons)
    )  # theirs, and generated colours for reasons their palette lacks
    lut = RiskLUT(p_safe, reason, tuple(names), tuple(reasons), palette)
    report = dict(
        pairs=len(table) - skipped,
        skipped=skipped,
        symmetric=bool(meta.get("symmetric", True)),
        conflict_policy=meta.get("conflict_policy", "mean"),
    )
    return lut, report


def import_original(
    checkpoint: str | os.PathLike,
    lut_model: str | os.PathLike,
    *,
    heads: int | None = None,
    max_distance: float | None = None,
) -> tuple[ModelBundle, PriorConfig, dict]:
    """The original likelihood checkpoint and ``lut_model/`` as one bundle.

    Returns:
        ``(bundle, prior, report)``: the bundle, the :class:`PriorConfig` with their τ and
        temperature (save it with the bundle: ``save_bundle(..., prior=prior)``), and a
        summary (categories, prototypes, pairs, skipped pairs, reasons, their table flags).

    Raises:
        FileNotFoundError: a missing file (named).
        ValueError: a malformed file, or parts that do not fit (feature widths).
    """
    import jax.numpy as jnp

    from jaxrisk.storage.interop import load_original_checkpoint

    lut_model = os.fspath(lut_model)
    if not os.path.isdir(lut_model):
        raise FileNotFoundError(f"no lut_model directory at {lut_model!r}")
    objects = read_object_lut(os.path.join(lut_model, "object_lut"))
    risk, report = read_pair_lut(os.path.join(lut_model, "pair_lut"), list(objects.names))
    config = _lut_json(os.path.join(lut_model, "config.json"))
    prior = PriorConfig(
        tau=float(config.get("tau", 0.65)), temperature=float(config.get("temperature", 20.0))
    )
    model = load_original_checkpoint(checkpoint, heads=heads, max_distance=max_distance)
    if model.cfg.features != objects.features:
        raise ValueError(
            f"the checkpoint expects c = {model.cfg.features} features but the prototypes have "
            f"{objects.features}: they come from different backbones"
        )
    risk = RiskLUT(
        jnp.asarray(risk.p_safe), jnp.asarray(risk.reason), risk.names, risk.reasons, risk.palette
    )
    training = dict(
        source="original authors", checkpoint=os.fspath(checkpoint), lut_model=lut_model
    )
    bundle = ModelBundle.create(model, objects, risk, training=training)
    report.update(
        categories=len(objects.names),
        prototypes=int(objects.centroids.shape[0]),
        reasons=len(risk.reasons),
        tau=prior.tau,
        temperature=prior.temperature,
    )
    return bundle, prior, report
