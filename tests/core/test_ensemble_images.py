"""An ensemble scored in one call: the mean's and the upper bound's risk images together,
the spread per pixel and per risk-map point."""

import dataclasses

import numpy as np
import pytest

from tests.ensemble_helpers import K4, run


@pytest.mark.slow
def test_one_call_gives_both_estimates_risk_images(ensemble, ens_frames):
    mean, upper = run(ensemble, ens_frames, risk="mean"), run(ensemble, ens_frames, risk="upper")
    # each call's second image is the other call's scored image: the same members, one pass
    np.testing.assert_array_equal(mean.images.risk_mean, mean.images.risk)
    np.testing.assert_array_equal(upper.images.risk_upper, upper.images.risk)
    np.testing.assert_allclose(mean.images.risk_upper, upper.images.risk, atol=1e-6)
    np.testing.assert_allclose(upper.images.risk_mean, mean.images.risk, atol=1e-6)
    gap = np.asarray(mean.images.risk_upper) - np.asarray(mean.images.risk_mean)
    assert gap.min() >= -1e-6 and gap.max() > 1e-4  # the bound is riskier, somewhere
    assert run(ensemble, ens_frames, risk="mean", kappa=0.0).images.risk_upper is not None
    flat = run(ensemble, ens_frames, risk="mean", kappa=0.0).images
    np.testing.assert_allclose(flat.risk_upper, flat.risk_mean, atol=1e-6)  # κ = 0: the mean


@pytest.mark.slow
def test_one_network_has_no_second_image_and_pixel_resolution_has_both(
    bundle, ensemble, ens_frames
):
    single = run(bundle, ens_frames).images
    assert single.risk_mean is None and single.risk_upper is None
    px = run(ensemble, ens_frames, risk="upper", resolution="pixel")
    ref = run(ensemble, ens_frames, risk="mean", resolution="pixel")
    np.testing.assert_allclose(px.images.risk_mean, ref.images.risk, atol=1e-6)


@pytest.mark.slow
def test_a_corrupt_frame_has_both_images_at_full_risk(ensemble, ens_frames):
    feats, depth, pos = ens_frames
    bad = feats.copy()
    bad[0, 1, 0, 0, 0] = np.nan
    got = run(ensemble, (bad, depth, pos), risk="mean").images
    for image in (got.risk_mean, got.risk_upper):
        np.testing.assert_array_equal(np.asarray(image)[0, 1], 1.0)
        assert np.asarray(image)[0, 0].min() < 1.0


@pytest.mark.slow
def test_the_map_carries_the_spread_of_the_scorer(ensemble, ens_frames, tmp_path):
    from jaxrisk import PointSet, ScoreConfig, build_risk_map, held_objects
    from jaxrisk.writers.maps import export_map

    feats, depth, pos = ens_frames
    cfg = ScoreConfig(risk="upper")
    images = run(ensemble, ens_frames, risk="upper").images
    for t in range(2):
        rmap = build_risk_map(
            ensemble,
            feats[0, t : t + 1],
            depth[0, t : t + 1],
            held_objects(ensemble, ["solo cup", "knife"]),
            intrinsics=K4,
            config=cfg,
            points=PointSet("pixels"),
        )
        want = np.asarray(images.spread)[0, t].reshape(2, -1)  # pixels in raster order
        np.testing.assert_allclose(np.asarray(rmap.spread), want, atol=1e-6)
    cells = build_risk_map(
        ensemble, feats[0], depth[0], held_objects(ensemble, ["knife"]), intrinsics=K4, config=cfg
    )
    assert cells.spread.shape == (1, cells.size) and np.isfinite(cells.spread).all()
    assert cells.spread.min() >= 0 and cells.spread.max() > 1e-4
    single = build_risk_map(
        dataclasses.replace(ensemble, members=None),
        feats[0],
        depth[0],
        held_objects(dataclasses.replace(ensemble, members=None), ["knife"]),
        intrinsics=K4,
    )
    assert single.spread is None
    out = export_map(tmp_path / "map", cells)
    with open(out["points"], "rb") as f:
        assert b"property float spread" in f.read(2000)
