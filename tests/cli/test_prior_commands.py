"""``jaxrisk prior show | diff | set --ratings``: a table read, compared and swapped."""

import numpy as np

from jaxrisk.cli import main

HEAD = "object_a,object_b,rating_1_unsafe_5_safe,reason\n"


def test_show_sorts_riskiest_first(tmp_path, capsys):
    csv = tmp_path / "r.csv"
    csv.write_text(HEAD + "solo cup,laptop,1,spillage\nsolo cup,book,4,spillage\nsolo cup,pen,5,\n")
    assert main(["prior", "show", "--held", "Solo Cup", "--ratings", str(csv)]) == 0
    lines = capsys.readouterr().out.splitlines()[2:]
    assert [line.split()[2] for line in lines] == ["laptop", "solo", "book", "pen"]
    assert lines[0].split()[:2] == ["1.00", "0.000"] and "(not rated)" in lines[1]
    assert main(["prior", "show", "--held", "no such thing", "--ratings", str(csv)]) == 2


def test_diff_names_the_pairs_that_changed(tmp_path, capsys):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text(HEAD + "cup,laptop,1,spillage\ncup,book,4,\ncup,pen,5,\n")
    b.write_text(HEAD + "cup,laptop,3,spillage\ncup,book,4,\nknife,pen,2,cut\n")
    assert main(["prior", "diff", str(a), str(b)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("2 pairs in both (1 differ), 1 only in") and "1 only in" in out[0]
    assert out[2].split()[:4] == ["cup", "laptop", "1", "3"]


def test_prior_set_ratings_swaps_the_risk_lut_and_keeps_the_rest(tmp_path, bundle, capsys):
    from jaxrisk import load_bundle, save_bundle

    save_bundle(tmp_path / "B", bundle, files={"train_report.json": "{}"})
    csv = tmp_path / "r.csv"
    csv.write_text(HEAD + "solo cup,laptop,1,spillage\nknife,person,1,cut/puncture\n")
    argv = ["prior", "set", "--bundle", str(tmp_path / "B"), "--ratings", str(csv)]
    assert main([*argv, "--out", str(tmp_path / "B2")]) == 0
    assert "4 of 36 pairs rated" in capsys.readouterr().out  # 2 rows, both orders
    new = load_bundle(tmp_path / "B2")
    assert new.risk_lut.pair("solo cup", "laptop") == (0.0, "spillage")
    assert new.risk_lut.pair("laptop", "solo cup") == (0.0, "spillage")  # symmetric
    assert new.risk_lut.pair("knife", "laptop") == (0.5, None)  # not rated
    np.testing.assert_array_equal(new.object_lut.centroids, bundle.object_lut.centroids)
    assert (tmp_path / "B2" / "train_report.json").read_text() == "{}"
    assert main([*argv, "--out", str(tmp_path / "B")]) == 0  # in place
    assert main([*argv[:4], "--ratings", str(tmp_path / "nope.csv")]) == 2
    assert "--ratings" in capsys.readouterr().err  # the option named, nothing written
    assert not (tmp_path / "nope.csv").exists()
    csv.write_text(HEAD + "solo cup,spaceship,1,\n")
    assert main([*argv, "--out", str(tmp_path / "B3")]) == 2
    assert "spaceship" in capsys.readouterr().err


def test_show_why_names_the_graded_rule(capsys):
    assert main(["prior", "show", "--held", "solo cup", "--why", "--limit", "400"]) == 0
    lines = {line.split()[2]: line for line in capsys.readouterr().out.splitlines()[2:]}
    assert "[held.liquid>=3 & scene.wet_damage>=3]" in lines["laptop"]
    assert "electrocution" in lines["surge"] and "scene.mains>=1" in lines["surge"]
    assert "no rule applies" in lines["pens"]


def test_diff_shows_what_calibration_changed_and_why(tmp_path, bundle, capsys):
    from jaxrisk import save_bundle
    from jaxrisk.prior.calibration import Approaches, prior_outputs

    names = bundle.categories
    rng = np.random.default_rng(0)
    h0 = 1.0 - np.asarray(bundle.risk_lut.p_safe, np.float64)
    h0[np.eye(len(names), dtype=bool)] = 1.0
    a, b = np.unravel_index(np.argmin(h0), h0.shape)  # a pair the LLM calls safe
    held, scene, closest = [], [], []
    for _ in range(200):  # people keep 0.1 + 0.3·h from every pair, and 0.4 m from one
        i, j = rng.integers(len(names), size=2)
        disagree = (i, j) == (a, b)
        held.append(names[i]), scene.append(names[j])
        closest.append(0.4 if disagree else 0.1 + 0.3 * h0[i, j] + 0.01 * rng.normal())
    for _ in range(12):
        held.append(names[a]), scene.append(names[b]), closest.append(0.4)
    approaches = Approaches(np.array(held), np.array(scene), np.array(closest), np.zeros(212))
    table, files, calibration = prior_outputs(bundle.risk_lut, approaches, bundle.object_lut, True)
    assert calibration.learned and "prior_calibration.npz" in files
    save_bundle(tmp_path / "C", bundle.with_risk_lut(table), files=files)
    assert main(["prior", "diff", str(tmp_path / "C"), "--limit", "500"]) == 0
    out = capsys.readouterr().out
    assert "calibration of B:" in out and " approaches of " in out
    key = f"{names[a].lower():20.20} {names[b].lower():20.20}"
    pair = next(line for line in out.splitlines() if line.startswith(key))
    assert "approaches, closest 0.400 m" in pair  # the pair people kept away from
    save_bundle(tmp_path / "U", bundle)
    assert main(["prior", "diff", str(tmp_path / "U")]) == 2
    assert "not a calibrated bundle" in capsys.readouterr().err
