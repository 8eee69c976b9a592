"""A bundle's integrity: the format version, the seal of ``meta.json`` and the SHA-256 of
every other file.

Format ``jaxrisk.bundle/2``: ``meta.json`` lists ``checksums`` (SHA-256 of every file of the
bundle but itself: arrays and extra files) and its ``seal`` (SHA-256 of its own content as
canonical JSON, without the seal), so that a flipped byte anywhere or a hand edit of
``meta.json`` is an error naming the file. Format ``jaxrisk.bundle/1`` (checksums of the
arrays only, no seal) and bundles without checksums still load, with a
:class:`BundleFormatWarning`, until saved again.
"""

import hashlib
import json
import os
import warnings

FORMAT = "jaxrisk.bundle/2"
OLD_FORMATS = ("jaxrisk.bundle/1",)  # read, with a warning


class BundleFormatWarning(UserWarning):
    """A bundle of an older format was loaded: parts of it are not verified."""


def seal(meta: dict) -> str:
    """SHA-256 of ``meta`` without its ``seal``: sorted keys, compact, UTF-8 JSON."""
    body = {k: v for k, v in meta.items() if k != "seal"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode()).hexdigest()


def check_integrity(meta, path: str) -> None:
    """Refuse what is not a bundle of a known format and a ``meta.json`` whose seal does
    not match; warn where an older format leaves parts unverified."""
    form = meta.get("format") if isinstance(meta, dict) else None
    if form not in (FORMAT, *OLD_FORMATS):
        raise ValueError(f"{path!r} is not a {FORMAT} bundle")
    if form == FORMAT and meta.get("seal") != seal(meta):
        raise ValueError(
            f"bundle {path!r} is corrupt: meta.json changed since it was saved "
            "(its seal does not match its content); restore it from a copy, or load the "
            "original and save it again (jaxrisk.save_bundle) to change it"
        )
    if form != FORMAT or "checksums" not in meta:
        warnings.warn(
            f"bundle {path!r} is of format {form} "
            f"{'with' if 'checksums' in meta else 'without'} array checksums: its meta.json"
            f"{'' if 'checksums' in meta else ' and arrays'} cannot be verified; save it "
            f"again to upgrade it to {FORMAT}",
            BundleFormatWarning,
            stacklevel=4,
        )


def checksums(bundle_dir: str, arrays_only: bool = False) -> dict[str, str]:
    """SHA-256 of every file of a bundle but ``meta.json``, by path relative to the bundle
    (``arrays_only``: under ``arrays/``, as format 1 recorded them)."""
    out = {}
    root = os.path.join(bundle_dir, "arrays") if arrays_only else bundle_dir
    for folder, _, files in os.walk(root):
        for name in files:
            full = os.path.join(folder, name)
            if os.path.relpath(full, bundle_dir) == "meta.json":
                continue
            digest = hashlib.sha256()
            with open(full, "rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    digest.update(block)
            out[os.path.relpath(full, bundle_dir).replace(os.sep, "/")] = digest.hexdigest()
    return dict(sorted(out.items()))


def verify(bundle_dir: str, meta: dict) -> None:
    """Raise a ValueError naming the first array file missing or changed since saving."""
    want = meta.get("checksums")
    if want is None:
        return  # saved before checksums existed
    have = checksums(bundle_dir, arrays_only=meta.get("format") != FORMAT)
    for name, digest in want.items():
        if name not in have:
            raise ValueError(f"bundle {bundle_dir!r} is incomplete: {name} is missing")
        if have[name] != digest:
            raise ValueError(
                f"bundle {bundle_dir!r} is corrupt: {name} changed since it was saved "
                "(SHA-256 mismatch); restore it from a copy or save the bundle again"
            )
