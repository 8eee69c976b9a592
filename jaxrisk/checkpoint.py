"""Save and restore a :class:`ModelBundle` with orbax-checkpoint.

A bundle is a directory:

- ``arrays/``: network parameters and the LUT arrays (orbax standard format);
- ``meta.json``: format version, the :class:`RiskFieldConfig` (including D), category
  names and the hazard-reason vocabulary.

Both are written into a temporary sibling directory that is renamed into place only when
complete, so an interrupted save never leaves a bundle that looks finished.
"""

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
from flax import nnx

from jaxrisk.bundle import ModelBundle
from jaxrisk.likelihood import RiskField, RiskFieldConfig
from jaxrisk.outputs import atomic_directory
from jaxrisk.prior import ObjectLUT, RiskLUT

FORMAT = "jaxrisk.bundle/1"


def _arrays(bundle: ModelBundle) -> dict:
    params = nnx.to_pure_dict(nnx.state(bundle.model, nnx.Param))
    return {
        "params": params,
        "centroids": bundle.object_lut.centroids,
        "centroid_category": bundle.object_lut.category,
        "p_safe": bundle.risk_lut.p_safe,
        "reason": bundle.risk_lut.reason,
    }


def save_bundle(path: str | os.PathLike, bundle: ModelBundle, *, overwrite: bool = False) -> None:
    """Write ``bundle`` to the directory ``path`` atomically.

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
    with atomic_directory(path) as tmp:
        with ocp.StandardCheckpointer() as ckptr:
            ckptr.save(os.path.join(tmp, "arrays"), _arrays(bundle))
        with open(os.path.join(tmp, "meta.json"), "w") as f:
            json.dump(meta, f, indent=1)


def load_bundle(path: str | os.PathLike) -> ModelBundle:
    """Restore a bundle written by :func:`save_bundle`; arrays are restored bitwise.

    Raises:
        FileNotFoundError: no bundle at ``path``.
        ValueError: not a jaxrisk bundle, or its arrays do not fit its config (the
            message lists every missing, unexpected and mismatched array).
    """
    path = os.path.abspath(os.fspath(path))
    meta_file = os.path.join(path, "meta.json")
    if not os.path.isfile(meta_file):
        raise FileNotFoundError(f"no jaxrisk bundle at {path!r} (missing meta.json)")
    try:
        with open(meta_file) as f:
            meta = json.load(f)
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"{meta_file!r} is not valid JSON: {err}") from err
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ValueError(f"{path!r} is not a {FORMAT} bundle")
    cfg = RiskFieldConfig.from_dict(meta["likelihood"])
    model = RiskField(cfg, rngs=nnx.Rngs(0))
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
    with ocp.StandardCheckpointer() as ckptr:
        try:
            stored = ckptr.metadata(arrays_dir).item_metadata.tree
        except Exception as err:
            raise ValueError(f"cannot read the arrays of bundle {path!r}: {err}") from err
        _compare(path, expected, stored)
        target = _as_strings(expected)
        arrays = ckptr.restore(arrays_dir, target)
    nnx.update(model, nnx.State(_as_state(arrays["params"])))
    lut = ObjectLUT(
        jnp.asarray(arrays["centroids"]), jnp.asarray(arrays["centroid_category"]), categories
    )
    risk = RiskLUT(
        jnp.asarray(arrays["p_safe"]), jnp.asarray(arrays["reason"]), categories, reasons
    )
    return ModelBundle(model, lut, risk)


def _as_strings(tree):
    if isinstance(tree, dict):
        return {str(k): _as_strings(v) for k, v in tree.items()}
    return tree


def _as_state(pure: dict) -> dict:
    # orbax restores dict keys as strings; nnx.List children are int-indexed.
    return {
        (int(k) if isinstance(k, str) and k.isdigit() else k): (
            _as_state(v) if isinstance(v, dict) else v
        )
        for k, v in pure.items()
    }


def _flatten(tree, prefix=""):
    out = {}
    for k, v in tree.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "/"))
        else:
            out[key] = v
    return out


def _compare(path: str, expected: dict, stored: dict) -> None:
    want = {k: (tuple(v.shape), np.dtype(v.dtype)) for k, v in _flatten(expected).items()}
    have = {k: (tuple(v.shape), np.dtype(v.dtype)) for k, v in _flatten(stored).items()}
    problems = [f"missing {k}" for k in sorted(set(want) - set(have))]
    problems += [f"unexpected {k}" for k in sorted(set(have) - set(want))]
    problems += [
        f"{k}: stored {have[k][0]} {have[k][1]}, config expects {want[k][0]} {want[k][1]}"
        for k in sorted(set(want) & set(have))
        if have[k] != want[k]
    ]
    if problems:
        raise ValueError(f"bundle {path!r} does not fit its config: " + "; ".join(problems))
