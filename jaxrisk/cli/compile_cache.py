"""The ``jaxrisk`` command's persistent XLA compilation cache.

A fresh process compiles every program it runs: for ``jaxrisk adapt`` on the embedded
default that is ~2 of its ~8 seconds. The command therefore keeps JAX's persistent
compilation cache in ``$XDG_CACHE_HOME/jaxrisk/xla`` (``~/.cache/jaxrisk/xla``), so a
second run loads the programs instead of compiling them. Only the command does this; the
library never changes JAX's global configuration (a user's own script enables the cache
with ``jax.config.update("jax_compilation_cache_dir", DIR)``).

* ``JAXRISK_COMPILATION_CACHE=off`` (or ``0``/``false``/``no``) turns it off;
  ``JAXRISK_COMPILATION_CACHE=DIR`` moves it.
* A user's own ``JAX_COMPILATION_CACHE_DIR`` wins: the command leaves JAX's settings alone.
* Compiled CPU code is specific to the CPU's instruction set, and JAX's cache key names
  only the device kind ("cpu"): entries live in a sub-folder per CPU model, instruction
  set and jaxlib version, so a home directory shared by different machines never loads
  code built for another CPU.
* The cache is capped at 2 GiB (least recently used entries go first), which also makes
  JAX take a file lock around every read and write: concurrent commands share it safely.
* A folder that cannot be created or written leaves the cache off. An entry that cannot
  be read (a write torn by a killed process) costs one compilation: JAX warns and
  compiles, and the command removes the damaged entry (:func:`forget`) so that the fresh
  program is stored in its place, with one ``warning:`` line.
"""

import hashlib
import os
import platform
import re
import sys
from collections.abc import Mapping
from importlib.util import find_spec

CPUINFO = "/proc/cpuinfo"  # read as text: importing jaxrisk.core would import JAX
ENV = "JAXRISK_COMPILATION_CACHE"
OFF = frozenset({"0", "off", "false", "no", "none"})
MIN_COMPILE_S = 0.3  # programs that compile faster than this are not worth a file
MAX_BYTES = 2 << 30
DAMAGED = re.compile(r"Error reading persistent compilation cache entry for '([^']+)'")
_active: list[str] = []  # the folder :func:`enable` turned on in this process


def machine_key(cpuinfo: str = CPUINFO) -> str:
    """A short name for what compiled code depends on here: architecture, CPU model and
    instruction-set flags, jaxlib version (``cpu-<12 hex digits>``)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        with open(cpuinfo) as f:
            lines = [ln for ln in f if ln.split(":")[0].strip() in _CPU_KEYS]
        lines = sorted(set(lines))
    except OSError:
        lines = [platform.processor()]
    try:
        jaxlib = version("jaxlib")
    except PackageNotFoundError:
        jaxlib = "?"
    text = "\n".join([platform.machine(), jaxlib, *lines])
    return "cpu-" + hashlib.sha256(text.encode()).hexdigest()[:12]


_CPU_KEYS = frozenset({"model name", "flags", "Features", "CPU implementer", "CPU part"})


def cache_dir(environ: Mapping[str, str] = os.environ, cpuinfo: str = CPUINFO) -> str | None:
    """The folder the command caches compiled programs in, or ``None`` where it should not
    (turned off, or the user set JAX's own ``JAX_COMPILATION_CACHE_DIR``)."""
    setting = environ.get(ENV)
    if setting is not None and setting.strip().lower() in OFF | {""}:
        return None
    if environ.get("JAX_COMPILATION_CACHE_DIR"):
        return None
    if setting:
        root = os.path.expanduser(setting)
    else:
        home = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        root = os.path.join(home, "jaxrisk", "xla")
    return os.path.join(os.path.abspath(root), machine_key(cpuinfo))


def enable(environ: dict[str, str] | None = None) -> str | None:
    """Turn the cache on for this process (before JAX is imported: through JAX's own
    environment variables, which its worker processes inherit; after: through
    ``jax.config``). Returns the folder, or ``None`` where it stays off."""
    environ = os.environ if environ is None else environ
    path = cache_dir(environ)
    if path is None:
        return None
    try:
        os.makedirs(path, exist_ok=True)
        usable = os.access(path, os.W_OK | os.X_OK)
    except OSError:
        usable = False
    if not usable:
        if environ.get(ENV):  # the user's own folder: say so (the default one: quietly off)
            import logging

            from jaxrisk.cli.logs import emit_line

            emit_line(logging.WARNING, f"{ENV}={environ[ENV]!r}: cannot write a cache there; "
                "compiling without one")  # fmt: skip
        return None
    if find_spec("filelock") is None:
        return None  # no lock without filelock: JAX refuses a size cap, writes would race
    settings = {
        "JAX_COMPILATION_CACHE_DIR": (path, str),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": (MIN_COMPILE_S, float),
        "JAX_COMPILATION_CACHE_MAX_SIZE": (MAX_BYTES, int),
    }
    for name, (value, _) in settings.items():
        environ.setdefault(name, str(value))
    if "jax" in sys.modules and environ is os.environ:  # too late for the variables
        import jax

        for name, (_, kind) in settings.items():
            jax.config.update(name.lower(), kind(environ[name]))
    if environ is os.environ:
        _active[:] = [path]
    return path


def forget(message: str) -> str | None:
    """Remove the entries a JAX warning ``message`` says could not be read, where they are
    in the folder this process's :func:`enable` turned on (never in a folder the user
    set for JAX). Returns the program's name, or ``None`` where the message is another."""
    match = DAMAGED.search(message)
    if match is None or not _active:
        return None
    name = match.group(1)
    for entry in os.listdir(_active[0]):
        if entry.startswith(name + "-") and entry.endswith(("-cache", "-atime")):
            try:
                os.remove(os.path.join(_active[0], entry))
            except OSError:
                pass
    return name
