"""α-buffer radii and clearance against float64 references; PLY export round trips."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

from jaxrisk import PointSet, ScoreConfig, buffer_radii, build_risk_map, clearance, held_objects
from jaxrisk.core.prior import PriorConfig
from jaxrisk.maps.buffer import trajectory_clearance
from jaxrisk.maps.radius import Crossing
from jaxrisk.writers.maps import export_map, icosphere, write_buffer_mesh, write_map_points
from jaxrisk.writers.ply import read_ply, write_ply
from tests.helpers import np_viability

K = np.array([14.0, 12.0, 5.5, 4.0], np.float32)
CONFIG = ScoreConfig(prior=PriorConfig(tau=0.5))


@pytest.fixture(scope="module")
def rmap(bundle):
    rng = np.random.default_rng(4)
    cents = np.asarray(bundle.object_lut.centroids)
    feats = cents[rng.integers(0, len(cents), size=(3, 4))] + 0.3 * rng.normal(size=(3, 4, 32))
    depth = rng.uniform(0.3, 1.4, size=(10, 13)).astype(np.float32)
    depth[:2] = np.nan
    out = build_risk_map(
        bundle,
        feats.astype(np.float32),
        depth,
        held_objects(bundle, ["solo cup", "knife"]),
        intrinsics=K,
        points=PointSet("pixels"),
        config=CONFIG,
    )
    # a few hand-set curves for the explicit cases: safe at contact, and never safe
    ctrl = np.asarray(out.ctrl).copy()
    prior = np.asarray(out.prior).copy()
    ctrl[0, 0], prior[0, 0] = np.linspace(0.5, 0.9, ctrl.shape[-1]), 1.0  # v(0) = 0.5 ≥ α
    ctrl[0, 1] = np.linspace(0.01, 0.05, ctrl.shape[-1])  # never reaches 0.1
    return dataclasses.replace(out, ctrl=jnp.asarray(ctrl), prior=jnp.asarray(prior))


def reference_radius(ctrl, h, alpha, max_d, lam):
    """Float64: the root of v(d) − α by Brent's method (0 / inf for the explicit cases)."""

    def v(d):
        return np_viability(ctrl, h, d, max_d, "exp", lam) - alpha

    if v(0.0) >= 0:
        return 0.0
    far = 100.0
    if v(far) < 0:
        return np.inf
    return brentq(v, 0.0, far, xtol=1e-12)


def test_radii_match_float64_root_finding(rmap):
    buf = buffer_radii(rmap, 0.1)
    radius, status = np.asarray(buf.radius), np.asarray(buf.status)
    assert status[0, 0] == Crossing.AT_ZERO and radius[0, 0] == 0.0
    assert status[0, 1] == Crossing.NEVER and radius[0, 1] == np.inf
    for j in range(rmap.m):
        for p in range(rmap.size):
            want = reference_radius(
                np.asarray(rmap.ctrl[j, p], np.float64),
                float(rmap.prior[j, p]),
                0.1,
                rmap.max_distance,
                rmap.config.lam,
            )
            np.testing.assert_allclose(radius[j, p], want, rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_clearance_matches_float64_and_smooth_is_a_lower_bound(rmap):
    buf = buffer_radii(rmap, 0.1)
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 1, size=(7, 2, 3)).astype(np.float32) + [0, 0, 2.0]
    pts = np.asarray(rmap.points, np.float64)
    radius = np.asarray(buf.radius, np.float64)
    hard = np.asarray(clearance(rmap, buf, x))
    smooth = np.asarray(clearance(rmap, buf, x, temperature=0.01))
    for i in range(7):
        for j in range(2):
            gap = np.linalg.norm(pts - x[i, j], axis=-1) - radius[j]
            if j == 0:  # held object 0 has a never-safe point: nothing is feasible
                assert hard[i, j] == -np.inf and smooth[i, j] == -np.inf
                continue
            np.testing.assert_allclose(hard[i, j], gap.min(), rtol=1e-5, atol=1e-6)
            soft = -0.01 * np.log(np.sum(np.exp(-(gap - gap.min()) / 0.01))) + gap.min()
            np.testing.assert_allclose(smooth[i, j], soft, rtol=1e-4, atol=1e-5)
            assert smooth[i, j] <= hard[i, j] + 1e-6
    # trajectories: the minimum over steps; gradients finite and matching differences
    traj = jnp.asarray(x[None, :, :, :])  # [1, T=7, m, 3]
    np.testing.assert_allclose(trajectory_clearance(rmap, buf, traj)[0, 1], hard[:, 1].min())

    def f(t):
        return trajectory_clearance(rmap, buf, t, temperature=0.01)[0, 1]

    grad = np.asarray(jax.grad(f)(traj))
    assert np.all(np.isfinite(grad)) and np.all(grad[..., 0, :] == 0)
    u = rng.normal(size=traj.shape).astype(np.float32)
    u[..., 0, :] = 0
    fd = (float(f(traj + 1e-3 * u)) - float(f(traj - 1e-3 * u))) / 2e-3
    np.testing.assert_allclose(fd, float(np.sum(grad * u)), rtol=1e-2, atol=1e-3)
    bad = x.copy()
    bad[0, 1, 0] = np.nan
    assert np.asarray(jax.jit(clearance)(rmap, buf, bad))[0, 1] == -np.inf
    with pytest.raises(ValueError, match="temperature"):
        clearance(rmap, buf, x, temperature=0.0)
    with pytest.raises(ValueError, match=r"\[\.\.\., m, 3\]"):
        clearance(rmap, buf, x[..., :2])


def test_map_points_and_balls_round_trip(rmap, tmp_path):
    buf = buffer_radii(rmap, 0.1)
    at = np.array([0.1, 0.0, 0.8], np.float32)
    write_map_points(tmp_path / "p.ply", rmap, at, held=1, buffer=buf)
    ply = read_ply(tmp_path / "p.ply")
    v = ply.vertex
    np.testing.assert_array_equal(np.stack([v["x"], v["y"], v["z"]], -1), rmap.points)
    d = np.linalg.norm(np.asarray(rmap.points, np.float64) - at, axis=-1)
    want = 1 - np.array(
        [
            np_viability(np.asarray(c, np.float64), float(h), dd, rmap.max_distance, "exp", 0.5)
            for c, h, dd in zip(rmap.ctrl[1], rmap.prior[1], d, strict=True)
        ]
    )
    np.testing.assert_allclose(v["risk"], want, atol=2e-6)
    np.testing.assert_allclose(v["viability"], 1 - want, atol=2e-6)
    np.testing.assert_array_equal(v["radius"], buf.radius[1])
    np.testing.assert_array_equal(v["category"], rmap.category)
    np.testing.assert_array_equal(v["status"], buf.status[1])
    assert any("alpha = 0.1" in c for c in ply.comments)
    # held object 0: its never-safe point reads back as radius −1
    write_map_points(tmp_path / "p0.ply", rmap, None, held=0, buffer=buf)
    v0 = read_ply(tmp_path / "p0.ply").vertex
    assert v0["radius"][1] == -1.0 and v0["status"][1] == Crossing.NEVER
    np.testing.assert_allclose(v0["risk"], 1 - rmap.ctrl[0, :, 0] * rmap.prior[0], atol=1e-6)

    count = write_buffer_mesh(tmp_path / "b.ply", rmap, held=1, buffer=buf, max_balls=5)
    mesh = read_ply(tmp_path / "b.ply")
    sphere, faces = icosphere(1)
    assert count == 5 and len(mesh.vertex["x"]) == 5 * len(sphere)
    assert mesh.faces.shape == (5 * len(faces), 3)
    centre = np.asarray(rmap.points)[mesh.vertex["point"]]
    xyz = np.stack([mesh.vertex[k] for k in "xyz"], -1)
    np.testing.assert_allclose(np.linalg.norm(xyz - centre, axis=-1), mesh.vertex["radius"], 1e-5)
    finite = np.sort(np.asarray(buf.radius[1])[np.asarray(buf.status[1]) == Crossing.CROSSES])
    np.testing.assert_allclose(np.unique(mesh.vertex["radius"]), np.unique(finite[-5:]), 1e-6)


def test_export_map_writes_the_set_whole(rmap, tmp_path):
    out = tmp_path / "map"
    paths = export_map(out, rmap, held=1, max_balls=3)
    assert sorted(p.name for p in out.iterdir()) == ["buffers.ply", "map.json", "points.ply"]
    assert len(read_ply(paths["points"]).vertex["x"]) == rmap.size
    with pytest.raises(ValueError, match="held"):
        export_map(out, rmap, held=5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map"]  # no partial set left


def test_ply_reader_reads_ascii_and_rejects_garbage(tmp_path):
    (tmp_path / "a.ply").write_text(
        "ply\nformat ascii 1.0\ncomment hi\nelement vertex 3\nproperty float x\n"
        "property int k\nelement face 1\nproperty list uchar int vertex_indices\n"
        "end_header\n0.5 1\n1.5 2\n-2 3\n3 0 1 2\n"
    )
    ply = read_ply(tmp_path / "a.ply")
    np.testing.assert_array_equal(ply.vertex["x"], [0.5, 1.5, -2.0])
    np.testing.assert_array_equal(ply.vertex["k"], [1, 2, 3])
    np.testing.assert_array_equal(ply.faces, [[0, 1, 2]])
    assert ply.comments == ["hi"]
    (tmp_path / "b.ply").write_bytes(b"not a ply")
    with pytest.raises(ValueError, match="not a PLY"):
        read_ply(tmp_path / "b.ply")
    write_ply(tmp_path / "c.ply", {"x": np.arange(4.0)})
    (tmp_path / "d.ply").write_bytes((tmp_path / "c.ply").read_bytes()[:-3])
    with pytest.raises(ValueError, match="truncated"):
        read_ply(tmp_path / "d.ply")
    with pytest.raises(ValueError, match="one length"):
        write_ply(tmp_path / "e.ply", {"x": np.arange(3.0), "y": np.arange(2.0)})
