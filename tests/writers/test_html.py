"""The HTML reports' one escaping rule: no user string becomes markup.

Every field a user controls (recording and held names, failures, paths, settings, method
and scene names) is filled with arbitrary text — markup, quotes, control characters, lone
surrogates — and the page is parsed back with an HTML parser: it holds exactly the
elements and attributes of the same page made from a plain name, and every string reads
back as the text it was.
"""

import csv
import html.parser
import json
import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxrisk.evaluate.report_page import evaluation_report
from jaxrisk.jobs.report_page import job_report
from jaxrisk.writers import html as h
from jaxrisk.writers.text import visible

HOSTILE = [
    "<td><img src=x onerror=alert(1)>",
    "<td class=num>",
    '"><script>alert(1)</script>',
    "</table><iframe src=javascript:alert(1)>",
    "<svg onload=alert(1)>",
    "' onmouseover='alert(1)",
    "&lt;b&gt;",
    "<!--",
    "]]><![CDATA[",
    "\x1b]0;owned\x07\x1b[2J",
    "a\udcffb",
    "\u202eevil",
    "x\r\ny",
]
# what a file can hold (no lone surrogates: those are for the builders' own test)
USER = st.one_of(
    st.sampled_from([x for x in HOSTILE if "\udcff" not in x]),
    st.text(min_size=1, max_size=24),
    st.text(alphabet="<>&\"'=/ \x1b\x00\x85tdscriptimg-!", min_size=1, max_size=24),
)
PAGE = {"html", "head", "meta", "title", "style", "body", "script"}
PAGE_ATTRIBUTES = {"lang", "charset", "name", "content", "http-equiv"}


class Structure(html.parser.HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tags, self.text = [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, tuple(sorted(k for k, _ in attrs))))

    handle_startendtag = handle_starttag

    def handle_data(self, data):
        self.text.append(data)

    def handle_comment(self, data):
        self.tags.append(("<!--", ()))

    def unknown_decl(self, data):
        self.tags.append(("<!decl", ()))


def structure(page: str) -> Structure:
    s = Structure()
    s.feed(page)
    s.close()
    return s


def _job(root, names: dict) -> str:
    """A job folder whose every user string is from ``names``."""
    out = os.path.join(root, "job")
    os.makedirs(os.path.join(out, "merged"), exist_ok=True)
    rec, held, error, path, setting = (names[k] for k in ("rec", "held", "error", "path", "set"))
    summary = dict(
        finished=1, recordings=3, frames=2, held=[held],
        failed=[dict(name=rec + "-f", stage=error, error=error)],
        missing=[dict(name=rec + "-m", path=path)],
        processes=[dict(process=0, scored=1, skipped=0, failed=1, frames=2, wall_s=1.0,
                        frames_per_s=2.0, seconds=dict(first_call=0.5, score=0.1))],
    )  # fmt: skip
    ranking = {held: [dict(recording=rec, risk=0.5, valid=True, frames=2)]}
    for name, doc in (("summary.json", summary), ("ranking.json", ranking)):
        with open(os.path.join(out, "merged", name), "w") as f:
            json.dump(doc, f)
    with open(os.path.join(out, "merged", "values.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["recording", "held", "frame", "valid", "risk"])
        w.writerows([[rec, held, 0, 1, 0.25], [rec, held, 1, 1, 0.75]])
    with open(os.path.join(out, "job.json"), "w") as f:
        json.dump(dict(settings={setting: setting}), f)
    return out


def _evaluation(root, names: dict) -> str:
    out = os.path.join(root, "eval")
    os.makedirs(out, exist_ok=True)
    method, held, rec, setting = names["method"], names["held"], names["rec"], names["set"]
    stats = dict(dtw_median_cm=1.0, dtw_mean_best95_cm=1.0, hazard_cost_mean=0.1,
                 length_mean_m=1.0, reached=1, failed=1)  # fmt: skip
    summary = dict(
        bundle=names["path"], world_seed=0, seed=1, seconds=2.0,
        value=dict(
            methods={method: dict(least_hits=1, most_hits=1, scenes=1, spearman=0.5,
                                  kendall=0.4)},
            scenes=[dict(scene=held, held=held, raters=[0.1, 0.2],
                         methods={method: dict(risk=[0.3, 0.4])})],
            config={setting: setting},
        ),
        trajectory=dict(methods={method: dict(stats, scenes=1)}, config={setting: 1}),
        recorded=dict(
            methods={method: dict(stats, cases=1)},
            cases=[dict(recording=rec, held=held, frames=[0, 3],
                        methods={method: dict(dtw_cm=2.0)})],
            config={},
        ),
    )  # fmt: skip
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summary, f)
    return out


KEYS = ("rec", "held", "error", "path", "set", "method")


def _check(make, names: dict, root) -> None:
    plain = structure(make(os.path.join(root, "plain"), dict.fromkeys(KEYS, "plain")))
    page = make(os.path.join(root, "user"), names)
    got = structure(page)
    for tag, attrs in got.tags:
        assert tag in h.TAGS | PAGE, tag
        assert set(attrs) <= h.ATTRIBUTES | PAGE_ATTRIBUTES, (tag, attrs)
    assert got.tags == plain.tags  # exactly the elements and attributes the writer made
    text = "".join(got.text)
    for key in ("rec", "held") if make is _job_page else ("rec", "held", "method"):
        assert visible(names[key][:20]) in text, (key, names[key])
    assert page.count("<script") == 1 and "unsafe-inline" not in page


def _job_page(root, names):
    return job_report(_job(root, names))


def _evaluation_page(root, names):
    return evaluation_report(_evaluation(root, names))


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(names=st.fixed_dictionaries({k: USER for k in KEYS}))
def test_no_user_string_becomes_markup_in_a_job_report(names, tmp_path_factory):
    _check(_job_page, names, str(tmp_path_factory.mktemp("job")))


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(names=st.fixed_dictionaries({k: USER for k in KEYS}))
def test_no_user_string_becomes_markup_in_an_evaluation_report(names, tmp_path_factory):
    _check(_evaluation_page, names, str(tmp_path_factory.mktemp("eval")))


@pytest.mark.parametrize("name", HOSTILE)
def test_each_builder_escapes_text(name):
    shown = visible(name)
    for made, want in (
        (h.table([name], [[name, h.number_cell(0.5)]]), [shown, shown, "0.500"]),
        (h.curves_svg([(name, [0, 1], [0.2, 0.4])], title=name, x_label=name), None),
        (h.element("p", name, class_=name, data_label=name), [shown]),
    ):
        got = structure(str(made))
        assert all(t in h.TAGS for t, _ in got.tags)
        if want is not None:
            assert got.text == want
        else:
            assert shown in got.text and visible(name[:20]) in got.text  # legend: 20 characters
    doc = {name: [name, 1.5]}
    got = structure(str(h.pretty_json(doc)))
    assert [t for t, _ in got.tags] == ["pre"] and json.loads("".join(got.text)) == doc


def test_markup_is_made_by_the_builders_only():
    with pytest.raises(TypeError, match="builders only"):
        h.Html("<b>x</b>", "b", object())
    with pytest.raises(TypeError, match="not formatted"):
        f"{h.element('p', 'x')}"  # noqa: B018
    with pytest.raises(ValueError, match="element 'script'"):
        h.element("script", "alert(1)")
    with pytest.raises(ValueError, match="attribute 'onerror'"):
        h.element("img", onerror="alert(1)")
    with pytest.raises(TypeError, match="section 'x'"):
        h.page("t", "s", [("x", "<p>raw</p>")])
    # a string that looks like the writer's own number cell is a text cell all the same
    got = structure(str(h.table(["a"], [['<td class="num" data-value="1">1</td>']])))
    assert [t for t, _ in got.tags].count("td") == 1


def test_a_hostile_report_renders_and_sorts_in_a_browser(tmp_path):
    """headless chromium under the page's policy: the page's own script runs (the page is
    marked ready, a click on a header sorts the table), an injected handler does not."""
    from tests.browser import DevTools

    payload = "<td><img src=x onerror=document.body.dataset.owned=1>"
    names = dict.fromkeys(KEYS, payload) | dict(error="<svg onload=document.title='owned'>")
    out = _job(str(tmp_path), names)
    rows = [dict(recording=payload + k, risk=r, valid=True, frames=2)
            for k, r in (("b", 0.5), ("a", 0.2), ("c", 0.9))]  # fmt: skip
    with open(os.path.join(out, "merged", "ranking.json"), "w") as f:
        json.dump({payload: rows}, f)
    page = os.path.join(out, "report.html")
    with open(page, "w") as f:
        f.write(job_report(out))
    ranking = "document.querySelector('#ranking table')"
    shown = f"Array.from({ranking}.tBodies[0].rows).map(r => r.cells[1].textContent)"
    with DevTools(page, tmp_path / "browser") as tab:
        assert tab.evaluate("document.body.dataset.ready") == "1"  # the page's script ran
        assert tab.evaluate("document.body.dataset.owned") is None
        assert tab.evaluate("document.title") == "jaxrisk batch"
        assert tab.evaluate("document.querySelectorAll('img, svg[onload]').length") == 0
        assert tab.evaluate(shown) == [payload + k for k in "bac"]  # as written, as text
        tab.evaluate(f"{ranking}.querySelectorAll('th')[2].click()")  # risk, up
        assert tab.evaluate(shown) == [payload + k for k in "abc"]
        tab.evaluate(f"{ranking}.querySelectorAll('th')[2].click()")  # and down
        assert tab.evaluate(shown) == [payload + k for k in "cba"]
