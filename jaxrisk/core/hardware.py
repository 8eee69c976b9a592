"""Whether this machine multiplies bfloat16 natively, and the warning when it does not.

``matmul_dtype="bfloat16"`` pays only where the device has bfloat16 matmul units: AMX or
AVX-512-BF16 on x86 (Sapphire Rapids and later Xeons, Zen 4 and later EPYCs), BF16 on
ARMv8.6+, GPUs of compute capability ≥ 8, TPUs. Elsewhere XLA emulates it: on a 2-core
AVX2 EPYC (Zen 3) ``jnp.dot`` 2048³ ran at 85 GFLOP/s in bfloat16 against 148 in float32
(torch's bfloat16 matmul at 1.2 GFLOP/s), so a bfloat16 program there is slower *and*
approximate. Preparing bfloat16 weights on such a machine warns once with
:class:`Bfloat16Warning`; silence it with
``warnings.filterwarnings("ignore", category=Bfloat16Warning)``.
"""

import functools
import platform as _platform
import warnings

import jax

CPUINFO = "/proc/cpuinfo"
X86_BF16_FLAGS = frozenset({"amx_bf16", "avx512_bf16"})
ARM_BF16_FLAGS = frozenset({"bf16"})


class Bfloat16Warning(RuntimeWarning):
    """bfloat16 matmuls were asked for on a device without bfloat16 matmul units."""


def _cpu_flags(cpuinfo: str) -> frozenset[str] | None:
    try:
        with open(cpuinfo) as f:
            text = f.read()
    except OSError:
        return None
    flags: set[str] = set()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in ("flags", "Features"):
            flags.update(value.split())
    return frozenset(flags) if flags else None


@functools.cache
def native_bfloat16(platform: str | None = None, cpuinfo: str = CPUINFO) -> bool | None:
    """Whether ``platform`` (default: JAX's default backend) has bfloat16 matmul units.

    CPUs are read from ``cpuinfo`` (``flags``/``Features`` lines). Returns ``None`` where
    it cannot tell (no ``cpuinfo``, e.g. macOS; a GPU that does not report its compute
    capability).
    """
    platform = platform or jax.default_backend()
    if platform == "tpu":
        return True
    if platform in ("gpu", "cuda", "rocm"):
        cc = getattr(jax.devices()[0], "compute_capability", None)
        try:
            return float(cc) >= 8.0
        except (TypeError, ValueError):
            return None
    if platform != "cpu":
        return None
    flags = _cpu_flags(cpuinfo)
    if flags is None:
        return None
    machine = _platform.machine().lower()
    wanted = ARM_BF16_FLAGS if machine in ("aarch64", "arm64") else X86_BF16_FLAGS
    return bool(flags & wanted)


def warn_if_emulated(matmul_dtype: str) -> None:
    """Warn (:class:`Bfloat16Warning`, once per process) when ``matmul_dtype`` is
    ``"bfloat16"`` and :func:`native_bfloat16` says the default backend lacks the units."""
    if matmul_dtype == "bfloat16" and native_bfloat16() is False:
        backend = jax.default_backend()
        hint = " (x86: no AMX or AVX-512-BF16)" if backend == "cpu" else ""
        warnings.warn(
            Bfloat16Warning(
                f"matmul_dtype='bfloat16' on a {backend} device without bfloat16 matmul "
                f"units{hint}: they are emulated, usually slower than float32 here "
                "(docs/scoring.md: 'float32 or bfloat16')"
            ),
            stacklevel=1,  # one location: Python's default filter shows it once per process
        )
