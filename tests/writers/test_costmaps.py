"""ROS exports read back as map_server reads them: every cell's centre, from the YAML's
origin and resolution, holds the costmap's value at that point (to the PGM's 8 bits)."""

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxrisk import CostMap, FrameMean, ScoreConfig
from jaxrisk.maps.costmap import costmap_frame_values
from jaxrisk.writers.costmaps import export_costmap
from tests.helpers import trilinear64  # the float64 reference of the costmap

SHAPE = (7, 5, 3)  # nodes: one compiled query per resolution


def read_map_server(folder, key: str) -> tuple[np.ndarray, np.ndarray]:
    """``(centres [N, 2], risks [N])`` of every cell, as map_server's loader and costmap_2d
    place them: the image's bottom row is cell row j = 0, cell (i, j) is centred at
    origin + (i + ½, j + ½) · resolution, ``mode: scale``, ``negate: 0`` → (255 − p) / 255."""
    doc = yaml.safe_load((folder / f"{key}.yaml").read_text())
    assert doc["mode"] == "scale" and doc["negate"] == 0 and doc["image"] == f"{key}.pgm"
    raw = (folder / doc["image"]).read_bytes()
    magic, size, depth, pixels = raw.split(b"\n", 3)
    assert magic == b"P5" and depth == b"255"
    width, height = (int(v) for v in size.split())
    image = np.frombuffer(pixels, np.uint8).reshape(height, width)
    res, (ox, oy, yaw) = float(doc["resolution"]), doc["origin"]
    assert yaw == 0.0
    j, i = np.mgrid[0:height, 0:width]
    centres = np.stack([ox + (i + 0.5) * res, oy + (j + 0.5) * res], -1).reshape(-1, 2)
    risks = (255.0 - image[height - 1 - j, i]) / 255.0
    return centres, risks.reshape(-1)


QUANTUM = 0.5 / 255  # the 8-bit PGM's rounding


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    res=st.floats(0.005, 0.5),
    origin=st.tuples(*[st.floats(-50, 50)] * 3),
    seed=st.integers(0, 2**16),
    layer=st.integers(0, SHAPE[2] - 1),
)
def test_a_map_server_round_trip_puts_every_value_where_it_was_computed(
    res, origin, seed, layer, tmp_path_factory
):
    values = np.random.default_rng(seed).uniform(0, 1, (1, *SHAPE)).astype(np.float32)
    config = ScoreConfig(frame_stat=FrameMean())
    cmap = CostMap(values, np.asarray(origin, np.float32), float(res), config)
    out = tmp_path_factory.mktemp("ros") / "cm"
    node0 = np.asarray(cmap.origin, np.float64)
    z = node0[2] + layer * res
    export_costmap(cmap, out, ["cup"], height=z + 0.3 * res)  # the nearest layer
    centres, risks = read_map_server(out, "cup")
    at = np.concatenate([centres, np.full((len(centres), 1), z)], -1)
    want = trilinear64(values[0].astype(np.float64), node0, res, at)  # the costmap, float64
    assert np.max(np.abs(risks - want)) <= QUANTUM + 1e-6
    # and half a cell off (where the old origin put them) is measurably wrong
    off = trilinear64(values[0].astype(np.float64), node0, res, at + [0.5 * res, 0.5 * res, 0])
    assert np.max(np.abs(risks - off)) > 0.01


def test_a_map_server_round_trip_at_4_cm_matches_the_costmaps_own_queries(tmp_path):
    """The target: read back at the cell centres, the export is the costmap's query (float32,
    as a planner reads it) to within 0.002."""
    yy, xx, zz = np.meshgrid(*[np.arange(n) for n in SHAPE], indexing="ij")
    values = (0.5 + 0.4 * np.sin(0.7 * yy + 0.3 * xx) * np.cos(0.5 * zz))[None].astype(np.float32)
    cmap = CostMap(values, np.array([-0.9, 0.35, 0.6], np.float32), 0.04,
                   ScoreConfig(frame_stat=FrameMean()))  # fmt: skip
    z = 0.6 + 2 * 0.04
    export_costmap(cmap, tmp_path / "cm", ["cup"], height=z)
    centres, risks = read_map_server(tmp_path / "cm", "cup")
    at = np.concatenate([centres, np.full((len(centres), 1), z)], -1)[:, None]  # [N, 1, 3]
    want = np.asarray(costmap_frame_values(cmap, at.astype(np.float32)).values)[:, 0]
    assert np.max(np.abs(risks - want)) < 0.002


def test_a_map_server_export_of_a_plane_and_its_geometry(tmp_path):
    values = np.linspace(0, 1, 20, dtype=np.float32).reshape(1, 5, 4, 1)
    cmap = CostMap(values, np.array([1.0, -2.0, 0.7], np.float32), 0.04,
                   ScoreConfig(frame_stat=FrameMean()), plane=2)  # fmt: skip
    export_costmap(cmap, tmp_path / "cm", ["cup"])
    doc = yaml.safe_load((tmp_path / "cm" / "cup.yaml").read_text())
    assert doc["origin"] == pytest.approx([0.98, -2.02, 0.0])
    centres, risks = read_map_server(tmp_path / "cm", "cup")
    assert centres[0] == pytest.approx([1.0, -2.0])  # cell (0, 0) centred on node (0, 0)
    np.testing.assert_allclose(risks, values[0, :, :, 0].T.reshape(-1), atol=0.002)
