"""``jaxrisk score --backbone``: RGB-D recordings and batches through a saved DINOv3, in-process."""

import json

import cv2
import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("transformers")

from jaxrisk import RiskFieldConfig, random_bundle, save_bundle  # noqa: E402
from jaxrisk.cli import main  # noqa: E402
from jaxrisk.readers.recording import Recording  # noqa: E402
from jaxrisk.readers.sources import mask_centroid  # noqa: E402
from jaxrisk.writers.recording import write_npz  # noqa: E402
from tests.conftest import CATEGORIES  # noqa: E402
from tests.torch_helpers import tiny_dinov3  # noqa: E402

T, H, W = 3, 32, 48


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("rgbd_cli")
    tiny_dinov3(0, perturb=0.0, num_register_tokens=1).save_pretrained(root / "dino")
    save_bundle(root / "bundle", random_bundle(RiskFieldConfig.tiny(), CATEGORIES, seed=2))
    rng = np.random.default_rng(0)
    recs = []
    for i in range(2):
        masks = np.zeros((T, H, W), np.int32)
        masks[:, 10:18, 8 + 8 * i : 16 + 8 * i] = 1  # the held cup, in a different place
        masks[:, 20:30, 30:44] = 2
        depth = rng.uniform(0.5, 1.0, (T, H, W)).astype(np.float32)
        depth[:, 0] = 0.0
        rec = Recording(
            depth=depth,
            masks=masks,
            intrinsics=np.array([40.0, 40.0, 24.0, 16.0], np.float32),
            object_ids=np.array([1, 2], np.int32),
            categories=("solo cup", "laptop"),
            held=np.array([1, 1, -1], np.int32),
            rgb=rng.integers(0, 256, (T, H, W, 3), dtype=np.uint8),
        )
        write_npz(root / f"rec{i}.npz", rec)
        recs.append(rec)
    np.savez(
        root / "batch.npz",
        rgb=np.stack([r.rgb for r in recs]),
        depth=np.stack([r.depth for r in recs]),
    )
    cv2.imwrite(str(root / "cup.png"), recs[0].rgb[0][..., ::-1])
    cv2.imwrite(str(root / "cup_mask.png"), (recs[0].masks[0] == 1).astype(np.uint8) * 255)
    return root, recs


@pytest.mark.slow
def test_held_position_is_the_back_projected_mask_centroid(files):
    _, recs = files
    rec = recs[0]
    k = np.asarray(rec.intrinsics, np.float64)
    nothing = mask_centroid(rec.depth[0], np.zeros_like(rec.masks[0], bool), k)
    assert np.isnan(nothing).all()  # no pixel of the mask: no position
    rows, cols = np.nonzero(rec.masks[0] == 1)
    z = rec.depth[0][rows, cols]
    np.testing.assert_allclose(
        mask_centroid(rec.depth[0], rec.masks[0] == 1, k),
        [np.mean((cols - 24) * z / 40), np.mean((rows - 16) * z / 40), z.mean()],
        rtol=1e-5,
    )


@pytest.mark.slow
def test_recordings_euclidean(files, capsys):
    root, _ = files
    out = root / "out_rec"
    argv = ["score", "--backbone", str(root / "dino"), "--bundle", str(root / "bundle")]
    argv += ["--input", str(root / "rec0.npz"), "--input", str(root / "rec1.npz")]
    argv += ["--held", "solo cup", "--held", "knife", "--out", str(out)]
    assert main([*argv, "--rerun", str(root / "rec.rrd")]) == 0
    lines = (out / "values.csv").read_text().splitlines()
    assert len(lines) == 1 + 2 * T * 2
    assert lines[0] == "recording,frame,time_s,held,risk,valid"
    rows = [line.split(",") for line in lines[1:]]
    assert {r[0] for r in rows} == {"rec0", "rec1"}
    assert all(np.isfinite(float(r[4])) for r in rows)
    assert {r[5] for r in rows if r[1] == "2"} == {"0"}  # unseen held object: invalid frame
    ranking = json.loads((out / "ranking.json").read_text())
    assert set(ranking) == {"solo cup", "knife"}
    assert "features (4, 6)" in capsys.readouterr().err
    _check_rerun(root / "rec.rrd", rows, ranking)


def _check_rerun(rrd, rows, ranking) -> None:
    """The recordings' Rerun log read back: valid frame values as values.csv has them, the
    held object where it was seen, the trajectory values as ranking.json."""
    from jaxrisk.readers.rerun_file import read_rrd

    got = read_rrd(rrd)
    for rec in ("rec0", "rec1"):
        for held, key in (("solo cup", "solo_cup"), ("knife", "knife")):
            want = [
                (int(r[1]), float(r[4])) for r in rows if (r[0], r[3], r[5]) == (rec, held, "1")
            ]
            logged = [(r["frame"], r["Scalars:scalars"][0]) for r in got[f"/{rec}/values/{key}"]]
            assert [f for f, _ in logged] == [f for f, _ in want] == [0, 1]  # frame 2: invalid
            np.testing.assert_allclose([v for _, v in logged], [v for _, v in want], atol=1e-6)
            entry = next(e for e in ranking[held] if e["recording"] == rec)
            traj = got[f"/{rec}/trajectory/{key}"][0]["Scalars:scalars"][0]
            assert traj == pytest.approx(entry["risk"], abs=1e-6)
        assert [r["frame"] for r in got[f"/{rec}/held/solo_cup"]] == [0, 1]  # seen, held
        assert len(got[f"/{rec}/held_path"][0]["LineStrips3D:strips"][0]) == 2
        assert len(got[f"/{rec}/camera/risk/knife"]) == T and len(got[f"/{rec}/camera/rgb"]) == T


@pytest.mark.slow
def test_rgb_batch_reference_image_shift_trick(files):
    root, _ = files
    out = root / "out_batch"
    argv = ["score", "--backbone", str(root / "dino"), "--bundle", str(root / "bundle")]
    argv += ["--input", str(root / "batch.npz"), "--distance", "depth", "--stride", "4"]
    argv += ["--held-image", str(root / "cup.png"), "--held-mask", str(root / "cup_mask.png")]
    argv += ["--images", "--out", str(out)]
    assert main(argv) == 0
    with np.load(out / "images.npz") as f:
        assert f["risk"].shape == (2, T, 1, H, W)
        assert np.isfinite(f["risk"]).all()


@pytest.mark.slow
def test_errors(files, capsys):
    root, _ = files
    base = ["score", "--bundle", str(root / "bundle"), "--out", str(root / "out_err")]
    assert main([*base, "--input", str(root / "batch.npz")]) == 2
    assert "needs --backbone" in capsys.readouterr().err
    argv = [*base, "--backbone", str(root / "dino"), "--input", str(root / "batch.npz")]
    two = ["--held-image", str(root / "cup.png")] * 2 + ["--held-mask", str(root / "cup_mask.png")]
    assert main([*argv, *two]) == 2
    assert "one --held-mask per --held-image" in capsys.readouterr().err
    assert main([*argv, "--held-image", str(root / "cup.png")]) == 2  # a photo: no auto mask
    assert "no uniform background" in capsys.readouterr().err
    assert main([*base, "--backbone", str(root / "nope"), "--input", str(root / "batch.npz")]) == 2
    assert "neither a checkpoint directory nor a hub id" in capsys.readouterr().err
    assert main([*argv[:-1], str(root / "missing.npz")]) == 2
    assert "no recording at" in capsys.readouterr().err
