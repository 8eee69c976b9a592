"""Files read and written defensively: decode failures name the file, output sets are
swapped whole, stale temporaries are cleaned, bad weights and tables are refused."""

import os
import pickle

import cv2
import numpy as np
import pytest

from jaxrisk.readers.arrays import NpzArrays, load_image, load_npy
from jaxrisk.readers.tables import read_json
from jaxrisk.writers import atomic


def test_decode_failures_are_value_errors_naming_the_file(tmp_path):
    np.savez(tmp_path / "ok.npz", a=np.arange(1000.0))
    data = (tmp_path / "ok.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    (tmp_path / "text.npz").write_text("not a zip")
    np.save(tmp_path / "one.npy", np.arange(3))
    (tmp_path / "pickle.npy").write_bytes(pickle.dumps({"x": 1}))
    np.save(tmp_path / "objects.npy", np.array([{"a": 1}], object), allow_pickle=True)
    for name in ("cut.npz", "text.npz"):
        with pytest.raises(ValueError, match=f"{name}: not a readable .npz file"):
            NpzArrays(tmp_path / name)
    with pytest.raises(ValueError, match="one.npy: expected an .npz archive"):
        NpzArrays(tmp_path / "one.npy")
    for name in ("pickle.npy", "objects.npy", "cut.npz"):
        with pytest.raises(ValueError, match=f"{name}: "):
            load_npy(tmp_path / name)
    with pytest.raises(FileNotFoundError):
        NpzArrays(tmp_path / "missing.npz")
    with NpzArrays(tmp_path / "ok.npz") as f:
        assert f.files == ["a"] and f["a"].shape == (1000,) and dict(f).keys() == {"a"}
    (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    with pytest.raises(ValueError, match="broken.png: cannot be decoded as an image"):
        load_image(str(tmp_path / "broken.png"), cv2.IMREAD_UNCHANGED)
    with pytest.raises(ValueError, match="gone.png: is missing"):
        load_image(str(tmp_path / "gone.png"), cv2.IMREAD_UNCHANGED)


def test_json_files_are_utf8_objects_named_on_failure(tmp_path):
    (tmp_path / "latin1.json").write_bytes(b'{"name": "caf\xe9"}')
    (tmp_path / "bad.json").write_text("{nope")
    (tmp_path / "bom.json").write_bytes(b'\xef\xbb\xbf{"a": 1}')
    with pytest.raises(ValueError, match="latin1.json: not UTF-8 text"):
        read_json(tmp_path / "latin1.json")
    with pytest.raises(ValueError, match="bad.json: not valid JSON"):
        read_json(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="is a directory"):
        read_json(tmp_path)
    assert read_json(tmp_path / "bom.json") == {"a": 1}


def test_backbone_files_are_checked(tmp_path):
    from jaxrisk.backbone.loading import read_config, read_safetensors

    (tmp_path / "config.json").write_bytes(b"\xff{}")
    with pytest.raises(ValueError, match="config.json' is not a UTF-8 JSON file"):
        read_config(str(tmp_path))
    (tmp_path / "config.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="expected a JSON object"):
        read_config(str(tmp_path))
    for index in ('{"metadata": {}}', '{"weight_map": {"w": "../../etc/passwd"}}'):
        (tmp_path / "model.safetensors.index.json").write_text(index)
        with pytest.raises(ValueError, match="expected a 'weight_map'"):
            read_safetensors(str(tmp_path))


def test_an_interrupted_set_leaves_the_old_one_and_nothing_else(tmp_path):
    out = tmp_path / "out"
    with atomic.atomic_directory(out, marker="values.csv", what="score") as tmp:
        (open(os.path.join(tmp, "values.csv"), "w")).write("old")
    with (
        pytest.raises(KeyboardInterrupt),
        atomic.atomic_directory(out, marker="values.csv", what="score") as tmp,
    ):
        (open(os.path.join(tmp, "values.csv"), "w")).write("new, half")
        assert tmp in atomic._IN_FLIGHT
        raise KeyboardInterrupt
    assert (out / "values.csv").read_text() == "old" and os.listdir(tmp_path) == ["out"]
    with atomic.atomic_directory(
        out, marker="values.csv", what="score"
    ) as tmp:  # killed: discard_in_flight is the exit path
        atomic.discard_in_flight()
        assert not os.path.exists(tmp) and not atomic._IN_FLIGHT
        os.makedirs(tmp)  # (so that the swap can finish for this test)
        open(os.path.join(tmp, "values.csv"), "w").close()
    assert os.listdir(tmp_path) == ["out"]


def test_stale_temporaries_of_a_killed_write_are_cleaned(tmp_path):
    (tmp_path / ".tmp-abcd1234values.csv").write_text("left by SIGKILL")
    (tmp_path / ".tmp-abcd1234other.csv").write_text("another file's")
    (tmp_path / "out.partial-12345678").mkdir()
    atomic.write_atomic(tmp_path / "values.csv", "a,b\n")
    assert sorted(os.listdir(tmp_path)) == [
        ".tmp-abcd1234other.csv",
        "out.partial-12345678",
        "values.csv",
    ]
    with atomic.atomic_directory(tmp_path / "out", marker="m", what="test") as tmp:
        open(os.path.join(tmp, "m"), "w").close()
    assert "out.partial-12345678" not in os.listdir(tmp_path)


def test_check_output_set(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(ValueError, match="exists and is not a directory"):
        atomic.check_output_set(tmp_path / "f", "values.csv", "score")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("x")
    with pytest.raises(ValueError, match="not a jaxrisk score output"):
        atomic.check_output_set(tmp_path / "mine", "values.csv", "score")
    with pytest.raises(PermissionError, match="cannot write in '/proc/jaxrisk'"):
        atomic.check_output_set("/proc/jaxrisk/out", "values.csv", "score")
    atomic.check_output_set(tmp_path / "new" / "deeper", "values.csv", "score")
    assert sorted(os.listdir(tmp_path)) == ["f", "mine", "new"]
    assert os.listdir(tmp_path / "new") == []  # the write test leaves nothing


def test_weights_must_be_finite_real_floats(bundle):
    from jaxrisk.storage.interop import (
        config_from_state_dict,
        riskfield_from_state_dict,
        riskfield_to_state_dict,
    )

    sd = riskfield_to_state_dict(bundle.model)
    cfg = bundle.config
    assert riskfield_from_state_dict(sd, cfg) is not None
    for change, match in (
        (lambda x: x.astype(np.complex64), "real floating point"),
        (lambda x: x.astype(np.int32), "real floating point"),
        (lambda x: np.where(np.arange(x.size).reshape(x.shape) == 0, np.nan, x), "NaN or inf"),
    ):
        bad = dict(sd, **{"input_proj.weight": change(sd["input_proj.weight"])})
        with pytest.raises(ValueError, match=match):
            riskfield_from_state_dict(bad, cfg)
    for heads in (True, 2.0, "4"):
        with pytest.raises(ValueError, match="heads must be a positive integer"):
            config_from_state_dict(sd, heads=heads)
