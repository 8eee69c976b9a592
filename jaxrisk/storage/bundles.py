"""Save and restore a :class:`~jaxrisk.ModelBundle` with orbax-checkpoint.

A bundle is a directory:

- ``arrays/``: network parameters and the LUT arrays (orbax standard format);
- ``meta.json``: format version, the :class:`RiskFieldConfig` (including D), category
  names, the hazard-reason vocabulary (and its legend colours, ``reason_palette``, where the
  bundle has its own), the prior settings it was made for (``prior``: ``tau``,
  ``temperature``, e.g. from the original authors' ``config.json``) and, for trained
  bundles, ``training`` (the training config and a data summary);
- any extra files given to :func:`save_bundle` (e.g. a training report).

``meta.json`` also records a SHA-256 of every other file of the bundle (``checksums``:
the arrays and the extra files) and a ``seal``: the SHA-256 of ``meta.json``'s own content
(its canonical JSON without the seal). Load verifies both — a flipped byte anywhere, or a
hand edit of ``meta.json`` (the network's ``heads``, D, the category names), is an error
naming the file, never silently wrong scores — and checks ``meta.json``'s keys, types and
ranges, each error naming the key. Bundles of format 1 (``meta.json`` not sealed, extra
files not covered) still load, with a :class:`BundleFormatWarning`, until saved again;
bundles saved before checksums existed load unverified, with the same warning.

Everything is written into a temporary sibling directory that is renamed into place only
when complete, so an interrupted save never leaves a bundle that looks finished.
"""

import dataclasses
import glob
import os
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxrisk.core.bundle import ModelBundle
from jaxrisk.core.likelihood import RiskField, RiskFieldConfig
from jaxrisk.core.nn import Network
from jaxrisk.core.prior import MISSING_PAIR, ObjectLUT, PriorConfig, RiskLUT
from jaxrisk.readers.tables import read_json
from jaxrisk.storage import trees
from jaxrisk.storage.integrity import (
    FORMAT,
    bundle_files,
    check_integrity,
    checksums,
    seal,
    verify,
)
from jaxrisk.storage.keys import mismatch_report
from jaxrisk.writers.atomic import atomic_directory, check_output_set, write_atomic, write_json


def _arrays(bundle: ModelBundle) -> dict:
    arrays = {
        "params": nnx.to_pure_dict(bundle.likelihood.params),
        "centroids": bundle.object_lut.centroids,
        "centroid_category": bundle.object_lut.category,
        "p_safe": bundle.risk_lut.p_safe,
        "reason": bundle.risk_lut.reason,
    }
    if bundle.members is not None:  # an ensemble: the members' parameters, stacked
        arrays["members"] = nnx.to_pure_dict(bundle.members.params)
    return arrays


def _check_values(arrays: dict, reasons: int, where: str) -> None:
    """Weights finite, P(safe) in [0, 1], categories and reasons in range, each error
    naming the array: a bundle that would score NaN or nonsense is never used or written."""
    flat = jax.tree_util.tree_flatten_with_path(arrays)[0]
    for key, value in flat:
        value = np.asarray(value)
        if np.issubdtype(value.dtype, np.floating) and not np.all(np.isfinite(value)):
            name = "/".join(str(getattr(k, "key", k)) for k in key)
            raise ValueError(f"{where}: array {name} holds NaN or inf")
    p = np.asarray(arrays["p_safe"])
    if p.size and not (p.min() >= 0 and p.max() <= 1):
        raise ValueError(f"{where}: p_safe must lie in [0, 1], got {p.min():g}…{p.max():g}")
    q = p.shape[0]
    cat = np.asarray(arrays["centroid_category"])
    if cat.size and not (cat.min() >= 0 and cat.max() < q):
        raise ValueError(
            f"{where}: centroid_category must lie in [0, {q}), got {cat.min()}…{cat.max()}"
        )
    r = np.asarray(arrays["reason"])
    if r.size and not (r.min() >= MISSING_PAIR and r.max() < reasons):
        raise ValueError(
            f"{where}: reason ids must lie in [{MISSING_PAIR}, {reasons}), got {r.min()}…{r.max()}"
        )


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
        ValueError: ``path`` is a file or a folder that is not a bundle (left as it is).
    """
    path = os.path.abspath(os.fspath(path))
    if os.path.exists(path) and not overwrite:
        raise FileExistsError(f"{path!r} exists; pass overwrite=True to replace it")
    if "meta.json" in (files or {}):
        raise ValueError("files: 'meta.json' is the bundle's own; give the extra file another name")
    check_output_set(path, "meta.json", "bundle", option="path")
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
    if bundle.members is not None:
        meta["members"] = bundle.ensemble_size
    arrays = _arrays(bundle)
    _check_values(arrays, len(bundle.risk_lut.reasons), f"cannot save bundle {path!r}")
    with atomic_directory(path, marker="meta.json", what="bundle") as tmp:
        trees.save(os.path.join(tmp, "arrays"), arrays)
        for name, content in (files or {}).items():
            write_atomic(os.path.join(tmp, name), content)
        meta["checksums"] = checksums(tmp)
        meta["seal"] = seal(meta)
        write_json(os.path.join(tmp, "meta.json"), meta)


def read_meta(path: str | os.PathLike) -> dict:
    """A bundle's ``meta.json`` (config, categories, reasons, training record).

    Raises:
        FileNotFoundError: no bundle at ``path``.
        ValueError: not valid JSON or not a jaxrisk bundle.
    """
    meta_file = os.path.join(os.path.abspath(os.fspath(path)), "meta.json")
    if not os.path.isfile(meta_file):
        olds = glob.glob(glob.escape(os.path.abspath(os.fspath(path))) + ".old-*")
        hint = f"; an interrupted save left the previous copy at {olds[-1]!r}" if olds else ""
        raise FileNotFoundError(
            f"no jaxrisk bundle at {os.fspath(path)!r} (missing meta.json){hint}"
        )
    meta = read_json(meta_file)
    check_integrity(meta, os.fspath(path))
    _check_meta(meta, meta_file)
    return meta


def _check_meta(meta: dict, where: str) -> None:
    """Keys, types and ranges of a bundle's meta.json, each error naming the key."""
    for key, kind in (
        ("likelihood", dict),
        ("categories", list),
        ("reasons", list),
        ("centroids", int),
    ):
        if key not in meta:
            raise ValueError(f"{where}: missing key {key!r}")
        if not isinstance(meta[key], kind) or isinstance(meta[key], bool):
            raise ValueError(f"{where}: {key!r} must be of type {kind.__name__}, got {meta[key]!r}")
    sums = meta.get("checksums", {})
    if not isinstance(sums, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in sums.items()
    ):
        raise ValueError(f"{where}: 'checksums' must map file names to SHA-256 strings")
    names = meta["categories"]
    if not names or not all(isinstance(n, str) and n.strip() for n in names):
        raise ValueError(f"{where}: 'categories' must be non-empty strings")
    if len({n.lower() for n in names}) != len(names):
        raise ValueError(f"{where}: 'categories' has duplicate names")
    if not all(isinstance(r, str) for r in meta["reasons"]):
        raise ValueError(f"{where}: 'reasons' must be strings")
    if meta["centroids"] < 1:
        raise ValueError(f"{where}: 'centroids' must be ≥ 1, got {meta['centroids']}")
    k = meta.get("members", 2)
    if not isinstance(k, int) or isinstance(k, bool) or k < 2:
        raise ValueError(f"{where}: 'members' must be an ensemble size ≥ 2, got {k!r}")
    try:
        RiskFieldConfig.from_dict(meta["likelihood"])
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: 'likelihood': {err}") from err


def load_bundle(path: str | os.PathLike) -> ModelBundle:
    """Restore a bundle written by :func:`save_bundle`; arrays are restored bitwise.

    Raises:
        FileNotFoundError: no bundle at ``path``.
        ValueError: not a jaxrisk bundle, or its arrays do not fit its config (the
            message lists every missing, unexpected and mismatched array).
    """
    path = os.path.abspath(os.fspath(path))
    meta = read_meta(path)
    if not os.path.isdir(os.path.join(path, "arrays")):
        raise ValueError(f"bundle {path!r} is incomplete: no arrays/ directory")
    verify(path, meta)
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
    k = meta.get("members")
    if k is not None:
        expected["members"] = jax.tree_util.tree_map(
            lambda x: jax.ShapeDtypeStruct((k, *x.shape), x.dtype), params
        )
    arrays_dir = os.path.join(path, "arrays")
    report = mismatch_report(trees.spec_of(expected), trees.specs(arrays_dir), noun="arrays")
    if report:
        raise ValueError(f"bundle {path!r} does not fit its config: {report}")
    arrays = trees.restore(arrays_dir, expected)
    _check_values(arrays, len(reasons), f"bundle {path!r}")
    nnx.update(model, nnx.State(trees.int_keys(arrays["params"])))
    lut = ObjectLUT(
        jnp.asarray(arrays["centroids"]), jnp.asarray(arrays["centroid_category"]), categories
    )
    palette = tuple(tuple(int(x) for x in c) for c in meta.get("reason_palette", ()))
    risk = RiskLUT(
        jnp.asarray(arrays["p_safe"]), jnp.asarray(arrays["reason"]), categories, reasons, palette
    )
    bundle = ModelBundle.create(model, lut, risk, training=meta.get("training"))
    if k is None:
        return bundle
    state = jax.tree_util.tree_map(lambda x: x, bundle.likelihood.params)  # its structure
    nnx.replace_by_pure_dict(state, trees.int_keys(arrays["members"]))
    return dataclasses.replace(bundle, members=Network(state, bundle.likelihood.graphdef))


def extra_files(path: str | os.PathLike, drop: tuple[str, ...] = ()) -> dict[str, bytes]:
    """A bundle's files besides ``meta.json`` and ``arrays/`` (a training report, the prior's
    edit log), name → content, to travel with an edited copy; ``drop`` leaves some out."""
    path = os.fspath(path)
    out = {}
    for name in bundle_files(path):  # plain files only, never a link or a FIFO
        if "/" not in name and name not in drop:
            with open(os.path.join(path, name), "rb") as f:
                out[name] = f.read()
    return out


def bundle_prior(path: str | os.PathLike) -> PriorConfig | None:
    """The prior settings saved with a bundle (``tau``, ``temperature``), or None."""
    settings = read_meta(path).get("prior")
    return None if settings is None else PriorConfig(**settings)
