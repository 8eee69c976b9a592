"""The LLM prior builder against a fake OpenAI-compatible server: good answers, malformed
JSON, out-of-range ratings, unknown names, 429s, 5xx, timeouts, servers without JSON-schema
support; the cache resumes after a kill; the CSV loads into a bundle."""

import json

import numpy as np
import pytest

from jaxrisk.prior.build import build_prior, ratings_csv, write_prior
from jaxrisk.prior.cache import PairCache
from jaxrisk.prior.llm import ChatEndpoint, EndpointError
from jaxrisk.prior.prompts import parse_ratings
from jaxrisk.storage.shipped import categories
from tests.llm_fake import FakeLLM, good_entries, good_rating, reply

NAMES = [n for n in categories() if n not in ("table",)][:19] + ["table"]  # 20, one support


@pytest.fixture
def fake():
    server = FakeLLM()
    yield server
    server.close()


def _endpoint(fake, **kw):
    return ChatEndpoint(fake.url, "fake", timeout=kw.pop("timeout", 5.0), backoff=0.01, **kw)


def _ok(held, scene, body):
    return None


def _text(content, status=200, headers=None, delay=0.0):
    return lambda held, scene, body: (status, headers or {}, content, delay)


def _edited(change):
    def fault(held, scene, body):
        entries = good_entries(held, scene)
        change(entries)
        return 200, {}, reply("Sure! ```json\n" + json.dumps({"ratings": entries}) + "\n```"), 0.0

    return fault


def test_every_fault_is_recovered_and_the_table_is_complete(fake, tmp_path):
    def no_schema(held, scene, body):
        if body.get("response_format", {}).get("type") == "json_schema":
            return 400, {}, '{"error": "response_format json_schema is not supported"}', 0.0
        return None

    fake.faults = [
        no_schema,  # falls back to json_object for the rest of the run
        _text(reply("I am not JSON")),
        _edited(lambda e: e[0].update(rating=9)),
        _edited(lambda e: e[0].update(object="a thing never asked about")),
        _edited(lambda e: e[0].update(rating=str(e[0]["rating"]), hazard=e[0]["hazard"].upper())),
        _edited(lambda e: e[-1].update(hazard="gremlins")),
        _text('{"error": "slow down"}', 429, {"Retry-After": "0"}),
        _text('{"error": "boom"}', 500),
        _text("late", delay=1.5),  # beyond the client's timeout: retried
    ]
    endpoint = _endpoint(fake, timeout=0.5)
    cache = PairCache(tmp_path / "cache.jsonl")
    table = build_prior(
        endpoint, NAMES, cache=cache, batch=8, concurrency=3, support=["table"], progress=False
    )
    assert not table.unresolved and len(table.answers) == 400
    assert table.by_rules == 20 and all(table.answers[h, "table"].rating == 5 for h in NAMES)
    for (h, s), a in table.answers.items():
        if s != "table":
            assert a.rating == good_rating(h, s), (h, s)
    assert endpoint._formats[0] == "json_object"
    assert len(cache) == 380  # every asked pair, once
    paths = write_prior(str(tmp_path / "prior"), table, endpoint)
    provenance = json.loads(open(paths[1]).read())
    assert provenance["counts"]["rated"] == 400 and provenance["model"] == "fake"
    # the CSV is the project's format and loads into a bundle
    from jaxrisk import RiskFieldConfig, load_bundle, random_bundle, save_bundle
    from jaxrisk.core.bundle import ModelBundle
    from jaxrisk.prior.ratings import risk_lut_from_csv

    lut = risk_lut_from_csv(paths[0], tuple(NAMES))
    h, s = NAMES[0], NAMES[1]
    assert lut.pair(h, s)[0] == (good_rating(h, s) - 1) / 4
    base = random_bundle(RiskFieldConfig.tiny(), tuple(NAMES), seed=0)
    save_bundle(tmp_path / "B", ModelBundle.create(base.model, base.object_lut, lut))
    np.testing.assert_array_equal(load_bundle(tmp_path / "B").risk_lut.p_safe, lut.p_safe)


def test_answers_still_bad_after_every_round_are_reported(fake, tmp_path):
    always = _edited(lambda e: [x.update(rating=0) for x in e if x["object"] == NAMES[3]])
    fake.faults = [always] * 50
    table = build_prior(
        _endpoint(fake),
        NAMES[:6],
        held=[NAMES[0]],
        cache=PairCache(tmp_path / "c.jsonl"),
        attempts=3,
        progress=False,
    )
    assert list(table.unresolved) == [(NAMES[0], NAMES[3])]
    assert "not a whole number in 1-5" in table.unresolved[NAMES[0], NAMES[3]]
    assert len(table.answers) == 5 and table.requests == 3  # one batch, re-asked twice
    assert fake.requests[-1]["messages"][-1]["content"].count(NAMES[3]) >= 1
    assert NAMES[1] not in json.loads(
        fake.requests[-1]["messages"][-1]["content"].split("Scene objects: ")[1].split("\n")[0]
    )  # a re-ask names only the pairs still missing


def test_an_interrupted_build_resumes_from_the_cache(fake, tmp_path):
    cache_file = tmp_path / "cache.jsonl"
    fake.faults = [_ok, _ok] + [_text('{"error": "down"}', 503)] * 100
    with pytest.raises(EndpointError, match="gave up after 2 attempts .*HTTP 503"):
        build_prior(
            _endpoint(fake, retries=1),
            NAMES,
            held=NAMES[:2],
            cache=PairCache(cache_file),
            batch=5,
            concurrency=1,
            progress=False,
        )
    done = len(PairCache(cache_file))
    assert done == 10  # the two answered batches are on disk
    with open(cache_file, "a") as f:
        f.write('{"key": ["fake", "rate-v1", "cut sho')  # a kill in the middle of a line
    fake.faults, before = [], len(fake.requests)
    cache = PairCache(cache_file)
    assert cache.damaged == 1 and len(cache) == done
    table = build_prior(
        _endpoint(fake), NAMES, held=NAMES[:2], cache=cache, batch=5, progress=False
    )
    assert table.from_cache == done and len(table.answers) == 40 and not table.unresolved
    assert len(fake.requests) - before == 6  # only the 30 missing pairs were asked
    assert len(PairCache(cache_file)) == 40 and PairCache(cache_file).damaged == 1


def test_the_command_end_to_end(fake, tmp_path, capsys):
    from jaxrisk.cli import main

    cats = tmp_path / "cats.txt"
    cats.write_text("\n".join(NAMES) + "\n")
    out = tmp_path / "prior"
    argv = ["prior", "build", "--url", fake.url, "--model", "fake", "--categories", str(cats)]
    assert main([*argv, "--out", str(out)]) == 0
    from jaxrisk.prior.attributes import load_attributes

    rules = 20 * sum("support" in load_attributes().of(n) for n in NAMES)  # tabletop ruleset
    text = capsys.readouterr()
    assert f"400 pairs rated ({rules} by rules, 0 from the cache, 20 requests)" in text.out
    rows = (out / "ratings.csv").read_text().splitlines()
    assert rows[0] == "object_a,object_b,rating_1_unsafe_5_safe,reason,rationale"
    assert len(rows) == 401
    assert main([*argv, "--out", str(out)]) == 0  # again: all from the cache, no request
    assert f"{400 - rules} from the cache, 0 requests" in capsys.readouterr().out
    assert main([*argv, "--out", str(out), "--held", "no such thing"]) == 2
    assert "error:" in capsys.readouterr().err
    fake.faults = [_text('{"error": "down"}', 503)] * 100
    bad = ["prior", "build", "--url", fake.url, "--model", "fake2", "--retries", "0"]
    assert main([*bad, "--categories", str(cats), "--out", str(tmp_path / "p2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error:") and "run again to continue" in err[-1]
    fake.faults = []
    listing = ["prior", "list-objects", "--url", fake.url, "--model", "fake"]
    assert main([*listing, "--setting", "kitchen", "--out", str(tmp_path / "c.txt")]) == 0
    listed = (tmp_path / "c.txt").read_text().splitlines()
    assert listed[:338] == list(categories()) and listed[338:] == [
        "coffee mug"
    ]  # kettle, laptop: known


def test_the_parser_is_tolerant_of_form_and_strict_on_content():
    scene = ["laptop", "book"]
    text = '```json\n{"laptop": {"rating": 1.0, "hazard": "Spillage", "why": "wet keys"},'
    text += ' "book": {"score": "5", "hazard": null}}\n```'
    answers, problems = parse_ratings(text, scene)
    assert not problems and answers["laptop"].rating == 1 and answers["book"].rating == 5
    assert answers["laptop"].hazard == "spillage" and answers["book"].hazard is None
    _, problems = parse_ratings('[{"object": "laptop", "rating": 2.5, "hazard": "spilage"}]', scene)
    assert "whole number" in problems["laptop"] and problems["book"].startswith("not answered")
    _, problems = parse_ratings('[{"object": "laptop", "rating": 2, "hazard": "spilage"}]', scene)
    assert "did it mean 'spillage'" in problems["laptop"]
    _, problems = parse_ratings('{"ratings": [{"object": "laptop", "rating": NaN}]}', scene)
    assert set(problems) == {"laptop", "book"}
    assert ratings_csv  # (the writer is covered end to end above)


def test_a_held_object_named_twice_is_asked_once(fake, tmp_path):
    table = build_prior(
        _endpoint(fake),
        NAMES[:4],
        held=[NAMES[0], NAMES[0].upper()],
        cache=PairCache(tmp_path / "c.jsonl"),
        progress=False,
    )
    assert table.held == (NAMES[0],) and len(table.answers) == 4 and len(fake.requests) == 1


def test_a_build_without_one_usable_answer_writes_nothing_and_fails(fake, tmp_path, capsys):
    from jaxrisk.cli import main

    fake.faults = [_edited(lambda e: [x.update(rating=0) for x in e])] * 50
    cats = tmp_path / "cats.txt"
    cats.write_text("\n".join(NAMES[:3]) + "\n")
    out = tmp_path / "prior"
    argv = ["prior", "build", "--url", fake.url, "--model", "fake", "--categories", str(cats)]
    assert main([*argv, "--attempts", "2", "--out", str(out)]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert len(err) == 1 and "no usable answer for any of 9 pairs" in err[0], err
    assert "not a whole number in 1-5" in err[0] and not out.exists()
