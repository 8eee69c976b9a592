"""Save and restore a :class:`~jaxrisk.ModelBundle` with orbax-checkpoint.

A bundle is a directory:

- ``arrays/``: network parameters and the LUT arrays (orbax standard format);
- ``meta.json``: format version, the :class:`RiskFieldConfig` (including D), category
  names, the hazard-reason vocabulary (and its legend colours, ``reason_palette``, where the
  bundle has its own), the prior settings it was made for (``prior``: ``tau``,
  ``temperature``, e.g. from the original authors' ``config.json``) and, for trained
  bundles, ``training`` (the training config and a data summary);
- any extra files given to :func:`save_bundle` (e.g. a training report).

Everything is written into a temporary sibling directory that is renamed into place only
when complete, so an interrupted save never leaves a bundle that looks finished.
"""

import json
import os
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.likelihood import RiskField, RiskFieldConfig
from jaxrisk.core.prior import ObjectLUT, PriorConfig, RiskLUT
from jaxrisk.io import trees
from jaxrisk.io.atomic import atomic_directory, write_atomic, write_json
from jaxrisk.io.keys import mismatch_report

FORMAT = "jaxrisk.bundle/1"


def _arrays(bundle: ModelBundle) -> dict:
    return {
        "params": nnx.to_pure_dict(bundle.likelihood.params),
        "centroids": bundle.object_lut.centroids,
        "centroid_category": bundle.object_lut.category,
        "p_safe": bundle.risk_lut.p_safe,
        "reason": bundle.risk_lut.reason,
    }


def _plain(value):
    """JSON-ready copy of a (frozen) mapping; NaN and inf become None."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def save_bundle(
    path: str | os.PathLike,
    bundle: ModelBundle,
    *,
    overwrite: bool = False,
    files: Mapping[str, str | bytes] | None = None,
    prior: PriorConfig | None = None,
) -> None:
    """Write ``bundle`` to the directory ``path`` atomically.

    Args:
        path: the bundle directory.
        bundle: what to save (its ``training`` record goes into ``meta.json``).
        overwrite: replace an existing bundle (the old one stays until the new one is
            complete).
        files: extra files (name → content) written into the bundle in the same swap.
        prior: the prior settings the bundle is meant to score with (``tau``,
            ``temperature``); :func:`bundle_prior` reads them back.

    Raises:
        FileExistsError: ``path`` exists and ``overwrite`` is false.
    """
    path = os.path.abspath(os.fspath(path))
    if os.path.exists(path) and not overwrite:
        raise FileExistsError(f"{path!r} exists; pass overwrite=True to replace it")
    meta = {
        "format": FORMAT,
        "likelihood": bundle.config.to_dict(),
        "categories": list(bundle.categories),
        "reasons": list(bundle.risk_lut.reasons),
        "centroids": int(bundle.object_lut.centroids.shape[0]),
    }
    if bundle.risk_lut.palette:
        meta["reason_palette"] = [list(map(int, c)) for c in bundle.risk_lut.palette]
    if prior is not None:
        meta["prior"] = {"tau": float(prior.tau), "temperature": float(prior.temperature)}
    if bundle.training is not None:
        meta["training"] = _plain(bundle.training)
    with atomic_directory(path) as tmp:
        trees.save(os.path.join(tmp, "arrays"), _arrays(bundle))
        write_json(os.path.join(tmp, "meta.json"), meta)
        for name, content in (files or {}).items():
            write_atomic(os.path.join(tmp, name), content)


def read_meta(path: str | os.PathLike) -> dict:
    """A bundle's ``meta.json`` (config, categories, reasons, training record).

    Raises:
        FileNotFoundError: no bundle at ``path``.
        ValueError: not valid JSON or not a jaxrisk bundle.
    """
    meta_file = os.path.join(os.path.abspath(os.fspath(path)), "meta.json")
    if not os.path.isfile(meta_file):
        raise FileNotFoundError(f"no jaxrisk bundle at {os.fspath(path)!r} (missing meta.json)")
    try:
        with open(meta_file) as f:
            meta = json.load(f)
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"{meta_file!r} is not valid JSON: {err}") from err
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ValueError(f"{os.fspath(path)!r} is not a {FORMAT} bundle")
    return meta


def load_bundle(path: str | os.PathLike) -> ModelBundle:
    """Restore a bundle written by :func:`save_bundle`; arrays are restored bitwise.

    Raises:
        FileNotFoundError: no bundle at ``path``.
        ValueError: not a jaxrisk bundle, or its arrays do not fit its config (the
            message lists every missing, unexpected and mismatched array).
    """
    path = os.path.abspath(os.fspath(path))
    meta = read_meta(path)
    cfg = RiskFieldConfig.from_dict(meta["likelihood"])
    model = nnx.eval_shape(lambda: RiskField(cfg, rngs=nnx.Rngs(0)))
    categories, reasons = tuple(meta["categories"]), tuple(meta["reasons"])
    q, kq = len(categories), int(meta["centroids"])
    params = nnx.to_pure_dict(nnx.state(model, nnx.Param))
    expected = {
        "params": jax.tree_util.tree_map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), params),
        "centroids": jax.ShapeDtypeStruct((kq, cfg.features), jnp.float32),
        "centroid_category": jax.ShapeDtypeStruct((kq,), jnp.int32),
        "p_safe": jax.ShapeDtypeStruct((q, q), jnp.float32),
        "reason": jax.ShapeDtypeStruct((q, q), jnp.int32),
    }
    arrays_dir = os.path.join(path, "arrays")
    report = mismatch_report(trees.spec_of(expected), trees.specs(arrays_dir), noun="arrays")
    if report:
        raise ValueError(f"bundle {path!r} does not fit its config: {report}")
    arrays = trees.restore(arrays_dir, expected)
    nnx.update(model, nnx.State(trees.int_keys(arrays["params"])))
    lut = ObjectLUT(
        jnp.asarray(arrays["centroids"]), jnp.asarray(arrays["centroid_category"]), categories
    )
    palette = tuple(tuple(int(x) for x in c) for c in meta.get("reason_palette", ()))
    risk = RiskLUT(
        jnp.asarray(arrays["p_safe"]), jnp.asarray(arrays["reason"]), categories, reasons, palette
    )
    return ModelBundle.create(model, lut, risk, training=meta.get("training"))


def bundle_prior(path: str | os.PathLike) -> PriorConfig | None:
    """The prior settings saved with a bundle (``tau``, ``temperature``), or None."""
    settings = read_meta(path).get("prior")
    return None if settings is None else PriorConfig(**settings)
