"""Bad feature data never makes a rollout look safer, and no NaN reaches a value or a file."""

import json

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from jaxrisk import FrameMax, FrameMean, FrameQuantile, ScoreConfig, Scorer, held_objects
from jaxrisk.writers.results import ranking_json, values_csv
from tests.helpers import footprint

B, T, h, w, C, HH, WW = 2, 3, 4, 5, 32, 8, 10
K = np.array([10.0, 10.0, 5.0, 4.0], np.float32)


@pytest.fixture(scope="module")
def scorers(bundle):
    return {
        name: Scorer(bundle, ScoreConfig(frame_stat=stat))
        for name, stat in (
            ("quantile", FrameQuantile(0.75)),
            ("mean", FrameMean()),
            ("max", FrameMax()),
        )
    }


def _batch(seed: int = 0):
    rng = np.random.default_rng(seed)
    feats = rng.normal(size=(B, T, h, w, C)).astype(np.float32)
    depth = rng.uniform(0.3, 1.0, (B, T, HH, WW)).astype(np.float32)
    pos = np.zeros((B, T, 1, 3), np.float32)
    pos[..., 2] = 0.4
    feats[1] = feats[0]  # rollout 1 starts as a copy of rollout 0
    depth[1] = depth[0]
    return feats, depth, pos


def _score(scorer, feats, depth, pos):
    return scorer(
        feats, depth, held_objects(scorer.bundle, ["solo cup"]), intrinsics=K, held_position=pos
    )


@pytest.mark.parametrize("stat", ["quantile", "mean", "max"])
def test_nan_cells_make_a_frame_corrupt_never_safer(scorers, stat):
    feats, depth, pos = _batch()
    feats[1, 1, :2] = np.nan  # half of one frame's grid of the copy
    feats[1, 2, 0, 0, 3] = np.inf
    r = _score(scorers[stat], feats, depth, pos)
    values, valid = np.asarray(r.frame_values), np.asarray(r.frame_valid)
    assert np.isfinite(values).all() and np.isfinite(np.asarray(r.trajectory_values)).all()
    assert valid[0].all() and valid[1, 0].all() and not valid[1, 1:].any()
    assert np.asarray(r.frame_corrupt)[1, 1:].all() and not np.asarray(r.frame_corrupt)[0].any()
    np.testing.assert_array_equal(values[1, 1:], 1.0)  # EMPTY_RISK
    traj = np.asarray(r.trajectory_values)[:, 0]
    assert traj[1] >= traj[0]  # the corrupted copy never ranks safer
    assert int(np.asarray(r.ranking)[0, 0]) == 0 or traj[0] == traj[1]


def test_zero_and_tiny_cells_are_invalid_pixels_and_scale_does_not_matter(scorers, bundle):
    feats, depth, pos = _batch(1)
    base = _score(scorers["quantile"], feats, depth, pos)
    scaled = _score(scorers["quantile"], feats * 1e-20, depth, pos)  # a whole frame's scale
    huge = _score(scorers["quantile"], feats * 1e30, depth, pos)
    for other in (scaled, huge):
        np.testing.assert_allclose(
            np.asarray(other.frame_values), np.asarray(base.frame_values), atol=1e-5
        )
    feats[0, 0, 0, :] = 0.0  # padding: a zero row of cells
    feats[0, 0, 3, 4] *= 1e-31  # one cell below DEAD_CELL (1e-30): no direction
    images = Scorer(bundle, ScoreConfig(outputs="images"))
    r = _score(images, feats, depth, pos)
    ok = np.asarray(r.images.valid)[0, 0, 0]
    assert not ok[:2].any()  # the pixels interpolating the zero row (rows 0–1 of 8)
    assert not ok[-1, -1] and ok[4, 3]
    assert np.asarray(r.frame_valid)[0, 0, 0] and not np.asarray(r.frame_corrupt)[0, 0, 0]
    assert np.isfinite(np.asarray(r.images.risk)).all()


@pytest.fixture(scope="module")
def image_scorers(bundle):
    return {
        res: Scorer(bundle, ScoreConfig(outputs="images", resolution=res))
        for res in ("grid", "pixel")
    }


@settings(
    max_examples=16, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    seed=st.integers(0, 2**16),
    exponent=st.floats(-29.0, 38.5),
    whole_cell=st.booleans(),
    resolution=st.sampled_from(["grid", "pixel"]),
)
def test_one_finite_cell_changes_nothing_outside_itsfootprint(
    image_scorers, seed, exponent, whole_cell, resolution
):
    """Locality: any finite value in one cell (1e-29 … 3e38, one component or the whole
    cell rescaled) leaves every pixel outside that cell's bilinear footprint, and every other
    frame, exactly as it was; the frame is not corrupt."""
    rng = np.random.default_rng(seed)
    feats, depth, pos = _batch(seed)
    scorer = image_scorers[resolution]
    base = _score(scorer, feats, depth, pos)
    f, i, j = rng.integers(0, T), rng.integers(0, h), rng.integers(0, w)
    value = np.float32(min(10.0**exponent, 3.4e38))
    if whole_cell:
        feats[0, f, i, j] = np.sign(feats[0, f, i, j]) * value
    else:
        feats[0, f, i, j, rng.integers(0, C)] = value
    got = _score(scorer, feats, depth, pos)
    assert not np.asarray(got.frame_corrupt).any()
    outside = ~(footprint(i, h, HH)[:, None] & footprint(j, w, WW)[None, :])
    before, after = np.asarray(base.images.risk), np.asarray(got.images.risk)
    np.testing.assert_allclose(after[0, f, 0][outside], before[0, f, 0][outside], atol=1e-6)
    others = np.ones((B, T), bool)
    others[0, f] = False
    np.testing.assert_allclose(
        np.asarray(got.frame_values)[others], np.asarray(base.frame_values)[others], atol=1e-6
    )
    assert np.isfinite(after).all()


def test_files_never_hold_nan(tmp_path):
    class Result:  # what a broken scorer could hand over
        frame_values = np.array([[[np.nan], [0.2]]])
        frame_valid = np.array([[[True], [True]]])
        trajectory_values = np.array([[np.inf]])
        trajectory_valid = np.array([[True]])
        ranking = np.array([[0]])

    text = values_csv(Result, ("solo cup",))
    assert "nan" not in text and "0,0,solo cup,1.000000,0" in text
    doc = json.loads(ranking_json(Result, ("solo cup",)))  # strict JSON parses
    assert doc["solo cup"][0] == {"rollout": 0, "risk": 1.0, "valid": False}


@settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    seed=st.integers(0, 2**16),
    kinds=st.lists(st.sampled_from(["nan", "inf", "-inf", "zero", "huge", "tiny"]), max_size=4),
    stat=st.sampled_from(["quantile", "mean", "max"]),
)
def test_fuzz_no_nan_and_corruption_never_helps(scorers, seed, kinds, stat):
    rng = np.random.default_rng(seed)
    feats, depth, pos = _batch(seed)
    depth[1][rng.random(depth[1].shape) < 0.2] = np.nan  # invalid depth is data
    depth[0] = depth[1]
    for kind in kinds:
        f, i, j = rng.integers(0, T), rng.integers(0, h), rng.integers(0, w)
        value = {
            "nan": np.nan,
            "inf": np.inf,
            "-inf": -np.inf,
            "zero": 0.0,
            "huge": 1e30,
            "tiny": 1e-30,
        }[kind]
        if kind in ("zero", "tiny"):
            with np.errstate(invalid="ignore"):  # inf · 0 is NaN: corrupt either way
                feats[1, f, i, j] *= value
        else:
            feats[1, f, i, j, rng.integers(0, C)] = value
    r = _score(scorers[stat], feats, depth, pos)
    values = np.asarray(r.frame_values)
    assert np.isfinite(values).all() and np.isfinite(np.asarray(r.trajectory_values)).all()
    bad = ~np.isfinite(feats[1]).all(axis=(1, 2, 3))
    np.testing.assert_array_equal(np.asarray(r.frame_corrupt)[1, :, 0], bad)
    assert not np.asarray(r.frame_valid)[1, bad].any()
    traj = np.asarray(r.trajectory_values)[:, 0]
    if bad.any():
        assert traj[1] >= traj[0] - 1e-6  # a corrupted copy never ranks safer


@settings(
    max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    shape=st.sampled_from([(2, 1, 3, 2), (3, 2, 2, 4), (2, 3, 4, 5)]),
    seed=st.integers(0, 2**16),
    share=st.floats(0.0, 1.0),
)
def test_fuzz_random_shapes_never_nan_and_never_safer(scorers, shape, seed, share):
    b, t, gh, gw = shape
    rng = np.random.default_rng(seed)
    feats = rng.normal(size=(b, t, gh, gw, C)).astype(np.float32)
    depth = rng.uniform(0.3, 1.0, (b, t, 2 * gh, 2 * gw)).astype(np.float32)
    feats[1], depth[1] = feats[0], depth[0]
    pick = rng.random(feats[1].shape) < share * 0.05  # NaN/inf/zero/huge entries in the copy
    feats[1][pick] = rng.choice([np.nan, np.inf, -np.inf, 0.0, 1e30], size=int(pick.sum()))
    pos = np.zeros((b, t, 1, 3), np.float32)
    pos[..., 2] = 0.4
    r = _score(scorers["quantile"], feats, depth, pos)
    for name in ("frame_values", "trajectory_values"):
        assert np.isfinite(np.asarray(getattr(r, name))).all(), name
    bad = ~np.isfinite(feats[1]).all(axis=(1, 2, 3))
    assert np.array_equal(np.asarray(r.frame_corrupt)[1, :, 0], bad)
    assert not np.asarray(r.frame_valid)[1, bad].any()
    traj = np.asarray(r.trajectory_values)[:, 0]
    if bad.any():
        assert traj[1] >= traj[0] - 1e-6
        order = list(np.asarray(r.ranking)[:, 0])
        assert order.index(0) < order.index(1) or traj[1] == traj[0]


def _saved(tmp_path, bundle, name="B"):
    from jaxrisk import save_bundle

    save_bundle(tmp_path / name, bundle, files={"train_report.json": '{"epochs": 3}\n'})
    return tmp_path / name


@pytest.fixture(scope="module")
def saved_bundle(tmp_path_factory, bundle):
    path = _saved(tmp_path_factory.mktemp("sealed"), bundle)
    files = sorted(p.relative_to(path).as_posix() for p in path.rglob("*") if p.is_file())
    return path, files


def _same_bundle(a, b) -> bool:
    import jax

    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    same = all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb, strict=True))
    return same and a.categories == b.categories and a.config == b.config


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    pick=st.integers(0, 10**6), where=st.floats(0.0, 1.0, exclude_max=True), bit=st.integers(0, 7)
)
def test_a_flipped_bit_in_any_bundle_file_is_refused_or_harmless(
    saved_bundle, bundle, pick, where, bit
):
    """Integrity: a bit flipped in any file of a saved bundle (meta.json, the arrays, the
    extra files) makes load fail with an error naming the bundle, or — a flip JSON cannot
    see, such as the case of a hex digit in an escape — loads exactly the saved bundle."""
    from jaxrisk import load_bundle

    path, files = saved_bundle
    assert "meta.json" in files and "train_report.json" in files
    name = files[pick % len(files)]
    target = path / name
    original = target.read_bytes()
    if not original:
        return
    data = bytearray(original)
    data[int(where * len(data))] ^= 1 << bit
    target.write_bytes(bytes(data))
    try:
        try:
            loaded = load_bundle(path)
        except ValueError as err:
            assert str(path) in str(err)
        else:
            assert _same_bundle(loaded, bundle), name
    finally:
        target.write_bytes(original)


def test_a_changed_or_missing_file_is_named(tmp_path, bundle):
    from jaxrisk import load_bundle

    path = _saved(tmp_path, bundle)
    meta = json.loads((path / "meta.json").read_text())
    files = sorted(meta["checksums"])
    assert "train_report.json" in files and "meta.json" not in files
    for name in (files[0], "train_report.json"):
        original = (path / name).read_bytes()
        (path / name).write_bytes(original + b" ")
        with pytest.raises(ValueError, match=f"corrupt: {name} changed since it was saved"):
            load_bundle(path)
        (path / name).write_bytes(original)
    load_bundle(path)  # restored: loads again
    (path / files[0]).unlink()
    with pytest.raises(ValueError, match=f"incomplete: {files[0]} is missing"):
        load_bundle(path)


@pytest.mark.parametrize(
    "change",
    [
        lambda m: m["likelihood"].update(heads=m["likelihood"]["heads"] * 2),
        lambda m: m["likelihood"].update(max_distance=5.0),
        lambda m: m.update(
            categories=[m["categories"][1], m["categories"][0], *m["categories"][2:]]
        ),
        lambda m: m["checksums"].popitem(),
    ],
)
def test_a_hand_edited_meta_json_is_refused(tmp_path, bundle, change):
    from jaxrisk import load_bundle
    from jaxrisk.cli import main

    path = _saved(tmp_path, bundle)
    meta = json.loads((path / "meta.json").read_text())
    change(meta)
    (path / "meta.json").write_text(json.dumps(meta, indent=1))
    with pytest.raises(ValueError, match="corrupt: meta.json changed since it was saved"):
        load_bundle(path)
    assert main(["bundle", "info", str(path)]) == 2  # not a silent exit 0


def test_a_format_1_bundle_loads_with_a_warning_until_saved_again(tmp_path, bundle, capsys):
    from jaxrisk import load_bundle, save_bundle
    from jaxrisk.storage.integrity import BundleFormatWarning, checksums

    path = _saved(tmp_path, bundle)
    meta = json.loads((path / "meta.json").read_text())
    meta.pop("seal")
    meta.update(
        format="jaxrisk.bundle/1",
        checksums={k: v for k, v in checksums(str(path)).items() if k.startswith("arrays/")},
    )
    (path / "meta.json").write_text(json.dumps(meta))
    import shutil

    from jaxrisk.cli import main

    shutil.copytree(path, tmp_path / "copy")
    assert main(["bundle", "info", str(tmp_path / "copy")]) == 0
    err = capsys.readouterr().err
    assert err.count("warning:") == 1 and "category and reason names" in err  # once, not twice
    with pytest.warns(BundleFormatWarning, match="save it again"):
        old = load_bundle(path)
    assert _same_bundle(old, bundle)
    save_bundle(path, old, overwrite=True)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _same_bundle(load_bundle(path), bundle)


@pytest.mark.parametrize(
    "change,match",
    [
        (lambda m: m["likelihood"].update(ln_eps=-1), r"'likelihood': .*ln_eps must be > 0"),
        (lambda m: m["likelihood"].update(heads=True), r"heads must be a positive int"),
        (lambda m: m.pop("categories"), r"missing key 'categories'"),
        (lambda m: m.update(categories=["cup", "Cup"] + m["categories"][2:]), "duplicate names"),
        (lambda m: m.update(categories=[3] + m["categories"][1:]), "non-empty strings"),
        (lambda m: m.update(centroids="many"), r"'centroids' must be of type int"),
    ],
)
def test_meta_json_is_validated_naming_the_key(tmp_path, bundle, change, match):
    from jaxrisk import load_bundle

    path = _saved(tmp_path, bundle)
    from jaxrisk.storage.integrity import seal

    meta = json.loads((path / "meta.json").read_text())
    change(meta)
    meta["seal"] = seal(meta)  # sealed again: what the checks see past the seal
    (path / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=match):
        load_bundle(path)


def test_a_bundle_without_arrays_is_named(tmp_path, bundle):
    import shutil

    from jaxrisk import load_bundle

    path = _saved(tmp_path, bundle)
    shutil.rmtree(path / "arrays")
    with pytest.raises(ValueError, match="incomplete: no arrays/ directory"):
        load_bundle(path)


def test_a_swap_killed_between_its_renames_is_recovered(tmp_path, bundle):
    import os

    from jaxrisk import load_bundle, save_bundle

    path = _saved(tmp_path, bundle)
    os.rename(path, f"{path}.old-deadbeef")  # killed after the first rename
    os.makedirs(f"{path}.partial-cafe0000")  # and a new copy half-written
    with pytest.raises(FileNotFoundError, match="interrupted save left the previous copy"):
        load_bundle(path)
    save_bundle(path, bundle, overwrite=True)  # the next swap puts things right first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["B"]
    load_bundle(path)


def test_csv_tables_accept_a_bom_and_name_bad_rows(tmp_path):
    from jaxrisk.prior.attributes import load_attributes
    from jaxrisk.prior.ratings import risk_lut_from_csv
    from jaxrisk.readers.tables import read_rows

    path = tmp_path / "ratings.csv"
    head = "object_a,object_b,rating_1_unsafe_5_safe,reason\n"
    path.write_bytes(("\ufeff" + head + "solo cup,laptop,1,spillage\n").encode("utf-8"))
    lut = risk_lut_from_csv(path, ("solo cup", "laptop"))  # Excel's "CSV UTF-8"
    assert lut.pair("solo cup", "laptop") == (0.0, "spillage")
    path.write_text(head + "solo cup,laptop,1,spillage\nsolo cup,laptop,2,spill,extra\n")
    with pytest.raises(ValueError, match="row 3: 5 fields where the header has 4"):
        risk_lut_from_csv(path, ("solo cup", "laptop"))
    path.write_text(head + "solo cup,laptop\n")
    with pytest.raises(ValueError, match="row 2: 2 fields where the header has 4"):
        read_rows(path, ())
    path.write_bytes(head.encode() + b"caf\xe9,laptop,1,x\n")
    with pytest.raises(ValueError, match="not a UTF-8 text CSV"):
        read_rows(path, ())
    with pytest.raises(ValueError, match="is a directory"):
        read_rows(tmp_path, ())
    attrs = tmp_path / "short.csv"
    attrs.write_text("category,wet\ncup\n")
    with pytest.raises(ValueError, match="row 2: 1 fields where the header has 2"):
        load_attributes(attrs)
    attrs = tmp_path / "attributes.csv"
    attrs.write_text("category,wet\ncup,1\nlaptop,0\nCup,0\n")
    with pytest.raises(ValueError, match="row 4: category 'Cup' already listed in row 2"):
        load_attributes(attrs)
