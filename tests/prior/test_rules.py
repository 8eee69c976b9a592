"""Rules on a risk LUT (``PriorRule``, ``apply_rules``, rule files, ``jaxrisk prior set``):
each pair checked against the rule's arithmetic, every change logged, visible in scores
without recompiling."""

import dataclasses
import json

import jax
import numpy as np
import pytest

from jaxrisk import PriorRule, ScoreConfig, Scorer, apply_rules, score
from jaxrisk.cli import main
from jaxrisk.core.prior import MISSING_PAIR, NO_REASON, RiskLUT

NAMES = ("solo cup", "laptop", "table", "knife", "person", "cereal box")


def lut_of(ratings, reasons_ids, vocab=("spillage", "cut")):
    """A LUT from a ratings matrix (NaN: never rated) and reason ids."""
    ratings = np.asarray(ratings, np.float64)
    missing = np.isnan(ratings)
    p = np.where(missing, 0.5, (np.nan_to_num(ratings) - 1) / 4).astype(np.float32)
    r = np.where(missing, MISSING_PAIR, reasons_ids).astype(np.int32)
    return RiskLUT(p, r, NAMES, vocab)


@pytest.fixture
def lut():
    rng = np.random.default_rng(0)
    ratings = rng.integers(1, 6, size=(6, 6)).astype(float)
    ratings[0, 4] = ratings[3, 1] = np.nan
    return lut_of(ratings, rng.integers(-1, 2, size=(6, 6)))


def ratings_of(lut):
    return 1 + 4 * np.asarray(lut.p_safe, np.float64)


def test_bounds_clamp_exact_sets_and_nothing_else_moves(lut):
    before = ratings_of(lut)
    rules = [
        PriorRule("solo cup", "*", at_most=2, reason="spillage"),  # row 0, every column
        PriorRule("knife", "person", rating=1, reason="stab"),  # a new reason
        PriorRule("*", "table", at_least=4),  # column 2, reasons kept
    ]
    new, edits = apply_rules(lut, rules)
    after, r0, r1 = ratings_of(new), np.asarray(lut.reason), np.asarray(new.reason)
    want = before.copy()
    want[0] = np.minimum(want[0], 2)
    want[3, 4] = 1
    want[:, 2] = np.maximum(want[:, 2], 4)
    np.testing.assert_allclose(after, want, atol=1e-6)
    assert new.reasons == ("spillage", "cut", "stab")
    assert r1[3, 4] == 2
    for j in range(6):  # the cap's reason lands only where the cap moved the rating
        moved = before[0, j] > 2 and j != 2
        want_reason = 0 if moved else r0[0, j]
        if j == 4:  # never rated, counted as 3: capped to 2 and now rated
            want_reason = 0
        if j != 2:
            assert r1[0, j] == want_reason, j
    untouched = np.ones((6, 6), bool)
    untouched[0], untouched[:, 2], untouched[3, 4] = False, False, False
    np.testing.assert_array_equal(r1[untouched], r0[untouched])
    assert r1[3, 1] == MISSING_PAIR  # never covered: still not rated
    changed = {(e.held, e.scene) for e in edits}
    moved = ~np.isclose(after, before) | (r1 != r0)
    assert changed == {(NAMES[i], NAMES[j]) for i, j in zip(*np.nonzero(moved), strict=True)}
    cup_person = next(e for e in edits if (e.held, e.scene) == ("solo cup", "person"))
    assert cup_person.before is None and cup_person.after == 2.0  # was never rated


def test_a_satisfied_bound_changes_nothing_and_later_rules_see_earlier(lut):
    new, edits = apply_rules(lut, [PriorRule("*", "*", at_least=1, at_most=5, reason="x")])
    assert edits == () and new.reasons == lut.reasons + ("x",)
    np.testing.assert_array_equal(new.reason, lut.reason)  # a missing pair stays missing
    new, edits = apply_rules(
        lut, [PriorRule("laptop", "table", rating=5), PriorRule("laptop", "table", at_most=3)]
    )
    assert ratings_of(new)[1, 2] == pytest.approx(3)
    assert [e.after for e in edits if (e.held, e.scene) == ("laptop", "table")][-1] == 3


def test_both_orders_selectors_and_globs(lut):
    degrees = {"liquid": np.array([3, 0, 0, 0, 0, 1]), "mains": np.array([0, 2, 0, 0, 0, 0])}
    new, _ = apply_rules(
        lut,
        [PriorRule("@liquid>=1", "@mains", rating=1, both_orders=True, reason="spillage")],
        degrees,
    )
    got = ratings_of(new)
    for i, j in ((0, 1), (5, 1), (1, 0), (1, 5)):
        assert got[i, j] == pytest.approx(1) and new.reason[i, j] == 0
    np.testing.assert_allclose(got[2:5], ratings_of(lut)[2:5])
    new, edits = apply_rules(lut, [PriorRule("*cup*", "*box", rating=2)])
    assert ratings_of(new)[0, 5] == pytest.approx(2)  # solo cup, cereal box: the one match
    moved = ~np.isclose(ratings_of(new), ratings_of(lut))
    moved[0, 5] = False
    assert not moved.any() and [(e.held, e.scene) for e in edits] in ([], [(NAMES[0], NAMES[5])])


@pytest.mark.parametrize(
    "rule, match",
    [
        (PriorRule("knif", "person", rating=1), "close matches: \\['knife'\\]"),
        (PriorRule("*spaceship*", "person", rating=1), "covers no category"),
        (PriorRule("@sharp", "person", rating=1), "no column 'sharp'"),
        (PriorRule("@liquid>=9", "person", rating=1), "covers no pair"),
        (PriorRule("@liquid=>2", "person", rating=1), "expected @column"),
    ],
)
def test_rules_that_name_nothing_are_errors(lut, rule, match):
    with pytest.raises(ValueError, match=match):
        apply_rules(lut, [rule], {"liquid": np.ones(6, int)})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(), "give a rating"),
        (dict(rating=0.5), "rating must lie in 1…5"),
        (dict(rating=float("nan")), "rating must lie"),
        (dict(rating=True), "must be a number"),
        (dict(rating=2, at_most=3), "either a rating or bounds"),
        (dict(at_least=4, at_most=3), "at_least 4 > at_most 3"),
        (dict(rating=2, reason=" "), "reason must be"),
    ],
)
def test_rule_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PriorRule("knife", "person", **kwargs)


def test_a_new_reason_keeps_the_own_palette_and_gets_a_colour(lut):
    own = RiskLUT(lut.p_safe, lut.reason, NAMES, lut.reasons, ((1, 2, 3), (4, 5, 6)))
    new, _ = apply_rules(own, [PriorRule("knife", "person", rating=1, reason="stab")])
    assert new.palette[:2] == own.palette and len(new.colours()) == 3


def test_edit_is_visible_in_scores_without_recompiling(bundle, tmp_path):
    import jaxrisk.core.scorer
    from jaxrisk import held_objects, load_bundle, save_bundle

    save_bundle(tmp_path / "B", bundle)
    bundle = load_bundle(tmp_path / "B")  # arrays committed to the device, as loaded
    cfg = ScoreConfig(outputs="values")
    cents = np.asarray(bundle.object_lut.centroids)
    feats = np.tile(cents[np.asarray(bundle.object_lut.category) == 1][:1], (1, 1, 2, 2, 1))
    depth = np.full((1, 1, 4, 4), 0.6, np.float32)  # laptop everywhere, the knife 5 cm away
    kw = dict(intrinsics=[4.0, 4.0, 2.0, 2.0], held_position=np.array([[[[0, 0, 0.55]]]]))
    scorer = Scorer(bundle, cfg)
    held = held_objects(scorer.bundle, ["knife"])
    first = float(scorer(feats, depth, held, **kw).frame_values[0, 0, 0])
    compiled = jaxrisk.core.scorer._SCORE._cache_size()
    for rating, reason in ((1, bundle.risk_lut.reasons[0]), (5, "a reason never seen")):
        edited, _ = apply_rules(
            bundle.risk_lut, [PriorRule("knife", "laptop", rating=rating, reason=reason)]
        )
        again = Scorer(bundle.with_risk_lut(edited), cfg)
        value = float(again(feats, depth, held, **kw).frame_values[0, 0, 0])
        assert (value > first) if rating == 1 else (value < first), (rating, value, first)
        first = value
    assert jaxrisk.core.scorer._SCORE._cache_size() == compiled  # no new program, new reason
    # the edited table is an ordinary leaf of the bundle: grad through score reaches it
    batch = scorer.batch(feats, depth, held, **kw)

    def total(p_safe):
        lut = dataclasses.replace(again.bundle.risk_lut, p_safe=p_safe)
        return score(dataclasses.replace(again.bundle, risk_lut=lut), batch, cfg).frame_values.sum()

    grad = np.asarray(jax.jit(jax.grad(total))(again.bundle.risk_lut.p_safe))
    assert np.isfinite(grad).all() and grad[3, 1] < 0 and np.count_nonzero(grad) == 1


RULES = "held,scene,rating,at_least,at_most,reason,both_orders\n"


def test_rule_file_rows_and_their_errors(tmp_path):
    from jaxrisk.prior.edits import read_rules

    f = tmp_path / "rules.csv"
    f.write_text(RULES + "knife,person,1,,,cut,\n# a comment,,,,,,\n@liquid,laptop,,,2,,yes\n")
    rules = read_rules(f)
    assert [r.source for r in rules] == ["rules.csv:2", "rules.csv:4"]
    assert rules[1].both_orders and rules[1].at_most == 2 and rules[1].reason is None
    for row, match in (
        ("knife,person,one,,,,\n", "row 2: rating 'one' is not a number"),
        ("knife,person,,,,,maybe\n", "row 2: both_orders 'maybe'"),
        ("knife,person,9,,,,\n", "row 2: .*rating must lie in 1…5"),
        ("knife,,1,,,,\n", "row 2: .*scene must be a non-empty"),
        ("", "no rule"),
    ):
        f.write_text(RULES + row)
        with pytest.raises(ValueError, match=match):
            read_rules(f)
    f.write_text("held,scene,rating,reasn\nknife,person,1,cut\n")  # a misspelt column
    with pytest.raises(ValueError, match="unknown column 'reasn' \\(did you mean 'reason'\\?\\)"):
        read_rules(f)


def test_prior_set_show_diff_and_the_log(tmp_path, bundle, capsys):
    from jaxrisk import load_bundle, save_bundle

    save_bundle(tmp_path / "B", bundle, files={"train_report.json": "{}"})
    b, b2 = str(tmp_path / "B"), str(tmp_path / "B2")
    reason = bundle.risk_lut.reasons[1]
    argv = ["prior", "set", "--bundle", b, "--held", "knife", "--scene", "person"]
    assert main([*argv, "--rating", "1", "--reason", reason, "--dry-run"]) == 0
    assert (
        "dry run" in capsys.readouterr().out and not (tmp_path / "B" / "prior_edits.json").exists()
    )
    assert main([*argv, "--rating", "1", "--reason", reason, "--out", b2]) == 0
    assert load_bundle(b2).risk_lut.pair("knife", "person") == (0.0, reason)
    assert load_bundle(b).risk_lut.pair("knife", "person") == bundle.risk_lut.pair(
        "knife", "person"
    )
    rules = tmp_path / "rules.csv"
    rules.write_text(RULES + "*,table,,4,,,\n")
    assert main(["prior", "set", "--bundle", b2, "--rules", str(rules)]) == 0  # in place
    out = capsys.readouterr().out
    log = json.loads((tmp_path / "B2" / "prior_edits.json").read_text())["edits"]
    assert log[0]["source"] == "command line" and log[0]["after"] == 1.0
    assert {e["source"] for e in log[1:]} == {"rules.csv:2"} and f"{len(log)} edits" in out
    assert (tmp_path / "B2" / "train_report.json").read_text() == "{}"
    assert main(["prior", "show", "--bundle", b2, "--held", "knife"]) == 0
    line = next(s for s in capsys.readouterr().out.splitlines() if " person " in s)
    assert "edited: held knife near person: rating = 1" in line and "[command line]" in line
    assert main(["bundle", "info", b2]) == 0
    assert "prior edit log (jaxrisk prior set): prior_edits.json" in capsys.readouterr().out
    assert main(["prior", "show", "--bundle", b2, "--edits"]) == 0
    assert f"{len(log)} edited pairs" in capsys.readouterr().out
    assert main(["prior", "diff", b, b2]) == 0
    diff = capsys.readouterr().out.splitlines()
    assert any(s.startswith("knife") and "[edited: command line]" in s for s in diff)
    # a swapped table starts a new log
    csv = tmp_path / "r.csv"
    csv.write_text("object_a,object_b,rating_1_unsafe_5_safe,reason\nknife,table,2,\n")
    assert main(["prior", "set", "--bundle", b2, "--ratings", str(csv), "--out", b2]) == 0
    assert not (tmp_path / "B2" / "prior_edits.json").exists()


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--held", "knife"], "give both --held and --scene"),
        (["--held", "knife", "--scene", "person"], "give --rating, --at-least or --at-most"),
        ([], "nothing to set"),
        (["--held", "knif", "--scene", "person", "--rating", "1"], "close matches"),
        (["--held", "knife", "--scene", "person", "--rating", "6"], "a rating in 1…5"),
        (["--held", "knife", "--scene", "person", "--rating", "nan"], "a rating in 1…5"),
        (["--rules", "no-such.csv"], "no-such.csv"),
        (["--held", "knife", "--scene", "person", "--rating", "1", "--out", "EXISTS"], "exists"),
    ],
)
def test_prior_set_user_errors_are_one_line(tmp_path, bundle, capsys, extra, match):
    from jaxrisk import save_bundle

    save_bundle(tmp_path / "B", bundle)
    (tmp_path / "EXISTS").mkdir()
    extra = [str(tmp_path / "EXISTS") if a == "EXISTS" else a for a in extra]
    try:
        code = main(["prior", "set", "--bundle", str(tmp_path / "B"), *extra])
    except SystemExit as exit:  # argparse's own refusals
        code = exit.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and match in err[0], err
    assert not (tmp_path / "B" / "prior_edits.json").exists()


def test_an_exact_rating_without_reason_rates_a_missing_pair_with_none(lut):
    new, edits = apply_rules(lut, [PriorRule("knife", "laptop", rating=2)])
    assert new.reason[3, 1] == NO_REASON and ratings_of(new)[3, 1] == pytest.approx(2)
    assert len(edits) == 1 and edits[0].before is None and edits[0].reason_after is None
