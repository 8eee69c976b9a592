"""Every table reader refuses a key given twice, naming the row — never "last one wins":
the shipped CSVs (category grades and attributes, graded rules), ratings,
held trajectories, pose streams, CSV headers and JSON objects."""

import os

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from jaxrisk.storage.shipped import data_path


def _lines(name: str) -> list[str]:
    with open(data_path(name), encoding="utf-8-sig") as f:
        return [line for line in f.read().splitlines() if line.strip()]


def _readers():
    from jaxrisk.prior.attributes import load_attributes
    from jaxrisk.prior.grades import load_graded_rules, load_grades

    return {
        "category_grades.csv": load_grades,
        "risk_grades.csv": load_graded_rules,
        "category_attributes.csv": load_attributes,
    }


SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@settings(max_examples=24, **SETTINGS)
@given(
    table=st.sampled_from(sorted(_readers())),
    pick=st.integers(0, 10**6),
    at=st.integers(0, 10**6),
)
def test_a_shipped_table_with_a_row_repeated_is_refused(tmp_path_factory, table, pick, at):
    header, *rows = _lines(table)
    again = rows[pick % len(rows)]
    where = 1 + at % (len(rows) + 1)  # anywhere after the header
    body = rows[: where - 1] + [again] + rows[where - 1 :]
    path = tmp_path_factory.mktemp("t") / table
    path.write_text("\n".join([header, *body]) + "\n")
    with pytest.raises(ValueError, match=r"row \d+: .*(already|again)"):
        _readers()[table](str(path))
    _readers()[table](data_path(table))  # the shipped one itself reads


@settings(max_examples=20, **SETTINGS)
@given(
    pairs=st.lists(
        st.sampled_from(["solo cup", "laptop", "table", "knife"]),
        min_size=2,
        max_size=2,
        unique=True,
    ),
    first=st.integers(1, 5),
    second=st.integers(1, 5),
    reasons=st.tuples(st.sampled_from(["spillage", ""]), st.sampled_from(["spillage", ""])),
)
def test_a_ratings_csv_with_a_conflicting_pair_is_refused(
    tmp_path_factory, pairs, first, second, reasons
):
    from jaxrisk.prior.ratings import risk_lut_from_csv

    a, b = pairs
    path = tmp_path_factory.mktemp("r") / "ratings.csv"
    path.write_text(
        "object_a,object_b,rating_1_unsafe_5_safe,reason\n"
        f"{a},{b},{first},{reasons[0]}\nsolo cup,person,3,\n{a.upper()},{b},{second},{reasons[1]}\n"
    )
    names = ("solo cup", "laptop", "table", "knife", "person")
    if (first, reasons[0]) == (second, reasons[1]):
        lut = risk_lut_from_csv(path, names)  # a plain repeat is harmless
        assert lut.pair(a, b)[0] == (first - 1) / 4
    else:
        with pytest.raises(ValueError, match=r"row 4: .* already rated in row 2"):
            risk_lut_from_csv(path, names)


def test_trajectory_and_pose_csvs_refuse_a_repeated_frame_or_time(tmp_path):
    from jaxrisk.readers.observation import read_trajectory
    from jaxrisk.readers.poses import read_stream

    class Source:
        path, numbers = "rec", np.arange(3)

        def __len__(self):
            return 3

    traj = tmp_path / "cup.csv"
    traj.write_text("frame,x,y,z\n0,0,0,1\n1,0,0,1\n2,0,0,1\n0,0.5,0,1\n")
    with pytest.raises(ValueError, match=r"cup.csv:5: frame 0 is listed again \(first at line 2\)"):
        read_trajectory(str(traj), Source())
    traj.write_text("frame,x,y,z\n0,0,0,1\n1,0,0,1\n2,0,0,1\n")
    assert read_trajectory(str(traj), Source()).shape == (3, 3)
    poses = tmp_path / "poses.csv"
    poses.write_text("t,x,y,z\n0.0,0,0,0\n0.1,0,0,0\n0.1,1,0,0\n")
    with pytest.raises(ValueError, match=r"row 4: time 0.1 is listed again"):
        read_stream(str(poses))


def test_csv_headers_and_json_objects_refuse_repeated_keys(tmp_path):
    from jaxrisk.readers.tables import read_json, read_rows

    (tmp_path / "a.csv").write_text("frame,x,x,z\n0,1,2,3\n")
    with pytest.raises(ValueError, match=r"names columns \['x'\] more than once"):
        read_rows(tmp_path / "a.csv", ("frame",))
    (tmp_path / "a.json").write_text('{"fx": 500, "fy": 500, "fx": 400}')
    with pytest.raises(ValueError, match="key 'fx' appears twice"):
        read_json(tmp_path / "a.json")


def test_a_manifest_with_a_byte_order_mark_reads_its_first_path(tmp_path):
    from jaxrisk.jobs.manifest import read_manifest

    (tmp_path / "rec.npz").write_bytes(b"")
    (tmp_path / "m.txt").write_bytes("\ufeffrec.npz fps=10\n".encode())
    (entry,) = read_manifest(str(tmp_path / "m.txt"))
    assert entry.path == os.path.join(str(tmp_path), "rec.npz") and entry.name == "rec"


def test_millimetres_stored_as_float_metres_are_refused_unless_the_scale_is_given(tmp_path):
    from jaxrisk.readers.sources import open_recording
    from tests import sources_fixtures as fx

    f = fx.frames()
    f["depth"] = f["depth"] * 1000.0  # float "metres" that are millimetres
    folder = fx.authors_arrays(str(tmp_path), f)
    with pytest.raises(ValueError, match=r"frame 0: median valid depth .* Give --depth-scale"):
        open_recording(folder).read(0, 1)
    depth = open_recording(folder, depth_scale=0.001).read(0, 2).depth
    assert 0.3 < np.nanmedian(depth[depth > 0]) < 1.6  # stated: read as the user says
    far = open_recording(folder, depth_scale=1.0).read(0, 1).depth  # stated: far is fine
    assert np.nanmedian(far[far > 0]) > 20
    for bad in (0, -1.0, float("nan"), float("inf"), "10", True):
        for key in ("fps", "depth_scale"):
            with pytest.raises(ValueError, match=f"{key} must be a finite number > 0"):
                open_recording(folder, **{key: bad})
