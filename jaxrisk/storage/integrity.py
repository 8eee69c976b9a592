"""A bundle's integrity: the format version, the seal of ``meta.json`` and the SHA-256 of
every other file.

Format ``jaxrisk.bundle/2``: ``meta.json`` lists ``checksums`` (SHA-256 of every file of the
bundle but itself: arrays and extra files) and its ``seal`` (SHA-256 of its own content as
canonical JSON, without the seal), so that a flipped byte anywhere or a hand edit of
``meta.json`` is an error naming the file. Only listed files are read; anything else in
the folder — a file ``meta.json`` does not list, a link, a FIFO, a device — is refused by
name, so nothing unverified travels into a bundle saved from this one. Format
``jaxrisk.bundle/1`` (checksums of the arrays only, no seal) and bundles without checksums
still load, with a :class:`BundleFormatWarning`, until saved again.
"""

import hashlib
import json
import os
import stat
import warnings

FORMAT = "jaxrisk.bundle/2"
OLD_FORMATS = ("jaxrisk.bundle/1",)  # read, with a warning


class BundleFormatWarning(UserWarning):
    """A bundle of an older format was loaded: parts of it are not verified."""


_warned: set[str] = set()  # bundles already warned about in this process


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
    if (form != FORMAT or "checksums" not in meta) and os.path.abspath(path) not in _warned:
        _warned.add(os.path.abspath(path))  # once per bundle and process: it is read twice
        warnings.warn(
            f"bundle {path!r} is of format {form} "
            f"{'with' if 'checksums' in meta else 'without'} array checksums: its meta.json "
            "(the category and reason names, the model's settings)"
            f"{'' if 'checksums' in meta else ' and arrays'} cannot be verified; save it "
            f"again to upgrade it to {FORMAT}",
            BundleFormatWarning,
            stacklevel=4,
        )


_KINDS = (
    (stat.S_ISLNK, "a symbolic link"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
)


def _kind(mode: int) -> str:
    for test, name in _KINDS:
        if test(mode):
            return name
    return "a special file"


def bundle_files(bundle_dir: str) -> list[str]:
    """Every file in a bundle, as paths relative to it with ``/`` (``meta.json`` left out),
    read without following links.

    Raises:
        ValueError: an entry that is not a regular file or a folder (a link, a FIFO, a
            device, a socket), by name: a bundle holds plain files only, and reading one of
            those could hang or read what is not the bundle's.
    """
    out = []
    pending = [""]
    while pending:
        below = pending.pop()
        with os.scandir(os.path.join(bundle_dir, below)) as found:
            for entry in found:
                rel = f"{below}/{entry.name}" if below else entry.name
                mode = entry.stat(follow_symlinks=False).st_mode
                if stat.S_ISDIR(mode):
                    pending.append(rel)
                elif stat.S_ISREG(mode):
                    if rel != "meta.json":
                        out.append(rel)
                else:
                    raise ValueError(
                        f"bundle {bundle_dir!r} holds {_kind(mode)}, {rel!r}: a bundle holds "
                        "plain files only — remove it (save_bundle never writes one)"
                    )
    return sorted(out)


def _sha256(bundle_dir: str, rel: str) -> str:
    """SHA-256 of a bundle's regular file (opened without following a link or blocking on a
    FIFO put there since it was listed)."""
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    fd = os.open(os.path.join(bundle_dir, rel), flags)
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise ValueError(f"bundle {bundle_dir!r}: {rel!r} is not a plain file")
        digest = hashlib.sha256()
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def checksums(bundle_dir: str) -> dict[str, str]:
    """SHA-256 of every file of a bundle but ``meta.json``, by path relative to the bundle."""
    return {rel: _sha256(bundle_dir, rel) for rel in bundle_files(bundle_dir)}


def verify(bundle_dir: str, meta: dict) -> None:
    """Check the files of a bundle against its ``meta.json``, reading only those it lists.

    Raises:
        ValueError: naming the first entry that is not a plain file, a file ``meta.json``
            does not list (format 2: every file is listed; format 1: every array), or a
            listed file missing or changed since saving.
    """
    present = bundle_files(bundle_dir)
    want = meta.get("checksums")
    if want is None:
        return  # saved before checksums existed
    if not isinstance(want, dict) or not all(isinstance(v, str) for v in want.values()):
        raise ValueError(f"bundle {bundle_dir!r}: meta.json's checksums are not a table")
    listed_only = present if meta.get("format") == FORMAT else [
        rel for rel in present if rel.startswith("arrays/")
    ]  # fmt: skip
    for rel in listed_only:
        if rel not in want:
            raise ValueError(
                f"bundle {bundle_dir!r} holds {rel!r}, which its meta.json does not list: "
                "not part of the bundle as saved — remove it, or load the bundle without it "
                "and save it again (jaxrisk.save_bundle) to include a file"
            )
    have = set(present)
    for name, digest in want.items():
        if name not in have:
            raise ValueError(f"bundle {bundle_dir!r} is incomplete: {name} is missing")
        if _sha256(bundle_dir, name) != digest:
            raise ValueError(
                f"bundle {bundle_dir!r} is corrupt: {name} changed since it was saved "
                "(SHA-256 mismatch); restore it from a copy or save the bundle again"
            )
