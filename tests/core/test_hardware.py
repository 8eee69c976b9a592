"""Whether bfloat16 is native here, and the warning where it is emulated."""

import platform
import warnings

import pytest
from flax import nnx

from jaxrisk.core import hardware
from jaxrisk.core.hardware import Bfloat16Warning, native_bfloat16
from jaxrisk.core.likelihood import RiskField, RiskFieldConfig
from jaxrisk.core.nn import Network, cast_kernels

X86 = platform.machine().lower() not in ("aarch64", "arm64")


def cpuinfo(tmp_path, flags: str) -> str:
    path = tmp_path / "cpuinfo"
    key = "flags" if X86 else "Features"
    block = f"processor\t: 0\nmodel name\t: test\n{key}\t\t: {flags}\n\n"
    path.write_text(block * 2)
    return str(path)


@pytest.mark.parametrize(
    ("flags", "native"),
    [
        ("fpu sse avx2 fma" if X86 else "fp asimd", False),
        ("avx2 avx512f avx512_bf16" if X86 else "fp asimd bf16", True),
        ("avx512f amx_bf16 amx_tile" if X86 else "asimd i8mm bf16", True),
        ("avx512f avx512_vnni avx_vnni" if X86 else "asimd i8mm", False),
    ],
)
def test_cpu_flags_decide(tmp_path, flags, native):
    assert native_bfloat16("cpu", cpuinfo(tmp_path, flags)) is native


def test_unknown_without_cpuinfo(tmp_path):
    assert native_bfloat16("cpu", str(tmp_path / "missing")) is None
    (tmp_path / "empty").write_text("processor : 0\n")
    assert native_bfloat16("cpu", str(tmp_path / "empty")) is None
    assert native_bfloat16("tpu") is True


@pytest.fixture
def model():
    return RiskField(RiskFieldConfig.tiny(), rngs=nnx.Rngs(0))


def test_emulated_bfloat16_warns_when_weights_are_prepared(model, monkeypatch):
    monkeypatch.setattr(hardware, "native_bfloat16", lambda: False)
    with pytest.warns(Bfloat16Warning, match="matmul_dtype='bfloat16'.*emulated"):
        model.inference_weights("bfloat16")
    with pytest.warns(Bfloat16Warning):
        cast_kernels(Network.of(model), "bfloat16")


@pytest.mark.parametrize(
    ("native", "dtype"), [(True, "bfloat16"), (None, "bfloat16"), (False, "float32")]
)
def test_no_warning_where_native_unknown_or_float32(model, monkeypatch, native, dtype):
    monkeypatch.setattr(hardware, "native_bfloat16", lambda: native)
    with warnings.catch_warnings():
        warnings.simplefilter("error", Bfloat16Warning)
        model.inference_weights(dtype)
