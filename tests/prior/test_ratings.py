"""Ratings CSVs → risk LUT: jaxrisk's files, the original authors', and their errors."""

import numpy as np
import pytest

from jaxrisk.prior.ratings import risk_lut_from_csv

NAMES = ("solo cup", "laptop", "table")


def write(tmp_path, text):
    path = tmp_path / "ratings.csv"
    path.write_text(text)
    return path


def test_csv_risk_lut_and_policies(tmp_path):
    path = write(
        tmp_path,
        "object_a,object_b,rating_1_unsafe_5_safe,reason\n"
        "Solo Cup,laptop,1,spillage\nsolo cup,table,5,\nsolo cup,laptop,2,spillage\n",
    )
    lut = risk_lut_from_csv(path, NAMES, duplicates="last")
    assert lut.pair("laptop", "solo cup") == (0.25, "spillage")  # last duplicate wins, symmetric
    assert lut.pair("table", "laptop") == (0.5, None)  # missing
    with pytest.raises(
        ValueError, match=r"ratings.csv, row 4: \('solo cup', 'laptop'\) already rated in row 2"
    ):
        risk_lut_from_csv(path, NAMES)  # conflicting duplicates: refused by default
    same = write(tmp_path, "object_a,object_b,rating_1_unsafe_5_safe,reason\n"
                 "solo cup,laptop,1,spillage\nSolo Cup,laptop,1,spillage\n")  # fmt: skip
    assert risk_lut_from_csv(same, NAMES).pair("solo cup", "laptop") == (0.0, "spillage")


@pytest.mark.parametrize(
    "text,match",
    [
        (
            "object_a,object_b,rating\nsolo cup,laptop,1\n",
            r"missing columns \['rating_1_unsafe_5_safe', 'reason'\]",
        ),
        (
            "object_a,object_b,rating_1_unsafe_5_safe,reason\nsolo cup,laptop,0,x\n",
            r"row 2: rating 0.0 outside 1…5",
        ),
        (
            "object_a,object_b,rating_1_unsafe_5_safe,reason\nsolo cup,laptop,bad,x\n",
            r"row 2: rating 'bad' is not a number",
        ),
        (
            "object_a,object_b,rating_1_unsafe_5_safe,reason\nsolo cup,labtop,2,x\n",
            r"row 2: unknown object category 'labtop'; close matches: \['laptop'\]",
        ),
    ],
)
def test_csv_errors_name_file_and_row(tmp_path, text, match):
    with pytest.raises(ValueError, match=match):
        risk_lut_from_csv(write(tmp_path, text), NAMES)


def test_csv_unknown_names_can_be_skipped(tmp_path):
    path = write(tmp_path, "object_a,object_b,rating_1_unsafe_5_safe,reason\nsolo cup,robot,1,x\n")
    assert np.all(np.asarray(risk_lut_from_csv(path, NAMES, unknown="skip").p_safe) == 0.5)


def test_held_column_is_explicit(tmp_path):
    """The original authors' CSV names the held object in object_b: with symmetric=False the
    default reading (object_a held) transposes every entry, held="object_b" does not."""
    path = write(
        tmp_path,
        "object_a,object_b,rating_1_unsafe_5_safe,reason\nlaptop,solo cup,1,spillage\n",
    )
    theirs = risk_lut_from_csv(path, NAMES, symmetric=False, held="object_b")
    assert theirs.pair("solo cup", "laptop") == (0.0, "spillage")  # held cup, scene laptop
    assert theirs.pair("laptop", "solo cup") == (0.5, None)
    ours = risk_lut_from_csv(path, NAMES, symmetric=False)
    assert ours.pair("laptop", "solo cup") == (0.0, "spillage")  # transposed
    with pytest.raises(ValueError, match="held must be"):
        risk_lut_from_csv(path, NAMES, held="object_c")


def test_authors_rating_policies_read_their_files_as_they_do(tmp_path):
    """Repeated and reverse-order rows, against the original PairLUT's insertion written
    out in plain Python; jaxrisk's own policies differ on the repeated pairs."""
    import numpy as np

    rows = [("mug", "laptop", 1, "spill"), ("laptop", "mug", 5, ""), ("mug", "laptop", 3, ""),
            ("knife", "mug", 2, "cut"), ("mug", "knife", 2, "cut"),
            ("book", "mug", 4, "")]  # fmt: skip
    path = tmp_path / "ratings.csv"
    path.write_text("object_a,object_b,rating_1_unsafe_5_safe,reason\n"
                    + "".join(f"{a},{b},{r},{w}\n" for a, b, r, w in rows))  # fmt: skip
    names = ("mug", "laptop", "knife", "book")
    for policy in ("mean", "first", "max"):
        table = {}
        for a, b, r, w in rows:  # the original's _insert, both orders
            for key in ((a, b), (b, a)):
                p = (r - 1) / 4
                if key not in table:
                    table[key] = (p, w)
                elif policy == "mean":
                    table[key] = ((table[key][0] + p) / 2, table[key][1] or w)
                elif policy == "max":
                    table[key] = (max(table[key][0], p), table[key][1] or w)
        lut = risk_lut_from_csv(path, names, duplicates=policy)
        for (a, b), (p, w) in table.items():
            assert lut.pair(a, b) == (pytest.approx(p), w or None), (policy, a, b)
    authors = risk_lut_from_csv(path, names, held="object_b")  # their files: mean by default
    assert authors.pair("mug", "laptop")[0] == pytest.approx(((0 + 1) / 2 + 0.5) / 2)
    last = risk_lut_from_csv(path, names, duplicates="last")
    gap = max(abs(last.pair(a, b)[0] - authors.pair(a, b)[0]) for a, b, _, _ in rows)
    assert gap == pytest.approx(0.5)  # keeping orders apart: up to 0.5 P(safe) off theirs
    with pytest.raises(ValueError, match="already rated in row 2"):
        risk_lut_from_csv(path, names)
    with pytest.raises(ValueError, match="duplicates must be one of"):
        risk_lut_from_csv(path, names, duplicates="median")
    assert np.isfinite(np.asarray(authors.p_safe)).all()
