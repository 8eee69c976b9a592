"""Self-contained HTML pages: tables, SVG value curves and embedded pictures, no network.

Everything a page needs is inside the one file — styles, the small script that sorts
tables and marks the page ready, SVG charts and PNG pictures as ``data:`` URIs — so a
report opens from a cluster's scratch folder, an e-mail or an air-gapped robot alike.

One escaping rule: markup is an :class:`Html` value, and only this module's builders
(:func:`element`, :func:`fragment`, :func:`table`, …) make one; every other value — a
recording's name, a category, an error message — is text, escaped where it is placed, so
no string can become an element or an attribute. The page's policy allows no inline
script or style but the page's own (by their SHA-256), and no network at all.
"""

import base64
import hashlib
import html
import json
import time

import cv2
import numpy as np

from jaxrisk.writers.pictures import hue
from jaxrisk.writers.text import visible

STYLE = """
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",sans-serif;margin:24px auto;
max-width:1180px;color:#1c1c1c;padding:0 16px}
h1{font-size:22px;margin:0 0 4px}h2{font-size:17px;margin:28px 0 8px;border-bottom:1px solid #ddd}
h3{font-size:14px;margin:14px 0 6px}.meta{color:#666}
table{border-collapse:collapse;margin:6px 0 12px}th,td{border:1px solid #ddd;padding:3px 8px;
text-align:left}th{background:#f3f3f3;cursor:pointer;user-select:none}td.num{text-align:right;
font-variant-numeric:tabular-nums}.bad{color:#b00020}.grid{display:flex;flex-wrap:wrap;gap:12px}
figure{margin:0}figcaption{font-size:12px;color:#444;max-width:320px}
pre{background:#f7f7f7;padding:8px;overflow:auto;max-height:420px;font-size:12px}
svg text{font:11px system-ui,sans-serif}.note{color:#666;font-style:italic}
"""

SCRIPT = """
document.querySelectorAll("table.sortable").forEach(function (table) {
  table.querySelectorAll("th").forEach(function (th, col) {
    th.addEventListener("click", function () {
      var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
      var up = th.dataset.order !== "up";
      rows.sort(function (a, b) {
        var x = a.cells[col].dataset.value || a.cells[col].textContent;
        var y = b.cells[col].dataset.value || b.cells[col].textContent;
        var nx = parseFloat(x), ny = parseFloat(y);
        var c = (isNaN(nx) || isNaN(ny)) ? x.localeCompare(y) : nx - ny;
        return up ? c : -c;
      });
      rows.forEach(function (r) { body.appendChild(r); });
      th.dataset.order = up ? "up" : "down";
    });
  });
});
window.addEventListener("load", function () {
  var images = Array.prototype.slice.call(document.images);
  document.body.dataset.tables = document.querySelectorAll("table").length;
  document.body.dataset.images = images.filter(function (i) {
    return i.complete && i.naturalWidth > 0;
  }).length;
  document.body.dataset.ready = "1";
});
"""


_MADE = object()  # only this module's builders make an Html

# the elements and attributes the pages use (a builder refuses any other: a typo in a
# report is an error, not markup nobody meant)
TAGS = frozenset(
    "a code div figcaption figure h1 h2 h3 img li line nav p polyline pre rect section "
    "span svg table tbody td text th thead tr ul".split()
)
VOID = frozenset({"img", "line", "polyline", "rect"})
ATTRIBUTES = frozenset(
    "alt aria-label class data-label data-value fill height href id points role src "
    "stroke stroke-width text-anchor transform width x x1 x2 xmlns y y1 y2".split()
)


class Html:
    """Markup made by this module's builders (never from a plain string: text is escaped).

    ``tag`` is the outermost element's name where the markup is one element (``""``
    otherwise). An ``Html`` is placed with :func:`element` or :func:`fragment`; formatting one
    into a string (an f-string) is refused, so markup is never assembled by hand.
    """

    __slots__ = ("markup", "tag")

    def __init__(self, markup: str, tag: str, made: object):
        if made is not _MADE:
            raise TypeError("Html is made by jaxrisk.writers.html's builders only")
        self.markup, self.tag = markup, tag

    def __str__(self) -> str:
        return self.markup

    def __format__(self, spec: str) -> str:
        raise TypeError(
            "an Html is placed with element() or fragment(), not formatted into a string"
        )

    def __repr__(self) -> str:
        return f"Html({self.markup[:60]!r}…)"


def esc(value) -> str:
    """``value`` as HTML text (attribute-safe: quotes escaped; control characters and lone
    surrogates spelled out, :func:`~jaxrisk.writers.text.visible`)."""
    return html.escape(visible(value), quote=True)


def _children(children) -> list:
    out = []
    for c in children:
        if isinstance(c, list | tuple):
            out += _children(c)
        elif c is not None:
            out.append(c)
    return out


def _inner(children) -> str:
    return "".join(c.markup if isinstance(c, Html) else esc(c) for c in _children(children))


def fragment(children) -> Html:
    """``children`` one after another: :class:`Html` as it is, anything else as text."""
    return Html(_inner(children), "", _MADE)


def _attribute(name: str) -> str:
    name = name.rstrip("_").replace("_", "-")
    if name not in ATTRIBUTES:
        raise ValueError(f"attribute {name!r} is not one the reports use ({sorted(ATTRIBUTES)})")
    return name


def element(tag: str, *children, **attributes) -> Html:
    """``<tag attributes>children</tag>``: children as in :func:`fragment`; attribute values are
    escaped text (``None``: left out); keyword ``class_`` is ``class``, ``data_value``
    is ``data-value``."""
    if tag not in TAGS:
        raise ValueError(f"element {tag!r} is not one the reports use ({sorted(TAGS)})")
    attrs = "".join(f' {_attribute(k)}="{esc(v)}"' for k, v in attributes.items() if v is not None)
    if tag in VOID:
        if _children(children):
            raise ValueError(f"<{tag}> takes no children")
        return Html(f"<{tag}{attrs}/>" if tag != "img" else f"<{tag}{attrs}>", tag, _MADE)
    return Html(f"<{tag}{attrs}>{_inner(children)}</{tag}>", tag, _MADE)


def number_cell(value, fmt: str = ".3f") -> Html:
    """A table cell for a number (right-aligned, sortable by value; non-finite: —)."""
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return element("td", "—", class_="num", data_value="")
    if isinstance(value, bool | int | np.integer):
        return element("td", str(int(value)), class_="num", data_value=str(int(value)))
    v = float(value)
    if not np.isfinite(v):
        return element("td", "—", class_="num", data_value="")
    return element("td", format(v, fmt), class_="num", data_value=f"{v:.9g}")


def table(head, rows, *, sortable: bool = True, cls: str = "") -> Html:
    """A table: ``head`` names, ``rows`` of cells — a ``<td>`` :class:`Html` (e.g.
    :func:`number_cell`) as it is, other :class:`Html` inside a cell, anything else as
    text."""
    classes = " ".join(c for c in ("sortable" if sortable else "", cls) if c)
    cells = [
        element("tr", [c if isinstance(c, Html) and c.tag == "td" else element("td", c)
                       for c in row])
        for row in rows
    ]  # fmt: skip
    return element(
        "table",
        element("thead", element("tr", [element("th", x) for x in head])),
        element("tbody", cells),
        class_=classes or None,
    )


def curves_svg(
    series,
    *,
    title: str = "",
    width: int = 560,
    height: int = 170,
    y_range: tuple[float, float] = (0.0, 1.0),
    x_label: str = "frame",
    y_label: str = "risk",
) -> Html:
    """An SVG line chart: ``series`` of ``(label, xs, ys)`` (NaN ys: gaps), a legend."""
    left, right, top, bottom = 40, 8, 18, 26
    pw, ph = width - left - right, height - top - bottom
    xs_all = [float(x) for _, xs, _ in series for x in xs]
    x0, x1 = (min(xs_all), max(xs_all)) if xs_all else (0.0, 1.0)
    x1 = x1 if x1 > x0 else x0 + 1.0
    y0, y1 = y_range

    def sx(x):
        return left + (float(x) - x0) / (x1 - x0) * pw

    def sy(y):
        return top + (1.0 - (min(max(float(y), y0), y1) - y0) / (y1 - y0)) * ph

    def f(v) -> str:
        return f"{v:.1f}"

    out = [
        element("rect", width="100%", height="100%", fill="#fff"),
        element("text", title, x=left, y=12),
    ]
    for frac in (0.0, 0.5, 1.0):
        y = y0 + frac * (y1 - y0)
        out.append(
            element("line", x1=left, x2=left + pw, y1=f(sy(y)), y2=f(sy(y)), stroke="#e5e5e5")
        )
        out.append(element("text", f"{y:g}", x=left - 4, y=f(sy(y) + 4), text_anchor="end"))
    for x in (x0, x1):
        out.append(element("text", f"{x:g}", x=f(sx(x)), y=top + ph + 12, text_anchor="middle"))
    out.append(element("text", x_label, x=left + pw / 2, y=height - 6, text_anchor="middle"))
    out.append(
        element(
            "text", y_label, x=10, y=top + ph / 2, transform=f"rotate(-90 10 {top + ph / 2})",
            text_anchor="middle",
        )
    )  # fmt: skip
    for k, (label, xs, ys) in enumerate(series):
        r, g, b = hue(k)
        colour = f"rgb({r},{g},{b})"
        runs, run = [], []
        for x, y in zip(xs, ys, strict=True):
            if y is None or not np.isfinite(y):
                runs, run = runs + ([run] if run else []), []
            else:
                run.append(f"{sx(x):.1f},{sy(y):.1f}")
        runs += [run] if run else []
        for points in runs:
            out.append(
                element(
                    "polyline", class_="curve", data_label=label, fill="none", stroke=colour,
                    stroke_width="1.6", points=" ".join(points),
                )
            )  # fmt: skip
        lx = left + 6 + 130 * (k % 4)
        ly = top + 10 + 12 * (k // 4)
        out.append(element("rect", x=lx, y=ly - 8, width=10, height=3, fill=colour))
        out.append(element("text", str(label)[:20], x=lx + 14, y=ly - 4))
    return element(
        "svg", out, xmlns="http://www.w3.org/2000/svg", width=width, height=height, role="img",
        aria_label=title,
    )  # fmt: skip


def png_image(picture, alt: str, max_width: int = 320) -> Html:
    """An ``<img>`` of an RGB ``uint8`` picture (or PNG file bytes / a PNG path), downscaled
    to ``max_width``, embedded as a ``data:`` URI."""
    if isinstance(picture, str | bytes) and not isinstance(picture, np.ndarray):
        if isinstance(picture, bytes):
            raw = picture
        else:
            with open(picture, "rb") as f:
                raw = f.read()
        picture = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
    rgb = np.asarray(picture, np.uint8)
    if rgb.shape[1] > max_width:
        h = max(1, round(rgb.shape[0] * max_width / rgb.shape[1]))
        rgb = cv2.resize(rgb, (max_width, h), interpolation=cv2.INTER_AREA)
    ok, data = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:
        raise ValueError(f"could not encode the picture {alt!r} as PNG")
    encoded = base64.b64encode(data.tobytes()).decode("ascii")
    return element(
        "img", alt=alt, width=rgb.shape[1], height=rgb.shape[0],
        src=f"data:image/png;base64,{encoded}",
    )  # fmt: skip


def pretty_json(doc) -> Html:
    """``doc`` as indented JSON in a ``<pre>``."""
    return element("pre", json.dumps(doc, indent=2, sort_keys=True, default=str))


def _policy_hash(source: str) -> str:
    return "'sha256-" + base64.b64encode(hashlib.sha256(source.encode()).digest()).decode() + "'"


# the page's policy: nothing from the network, pictures only as data: URIs, and no inline
# style or script but the page's own, by their hashes (an injected <script>, an onerror=
# handler or a style attribute would not run even if escaping ever failed)
POLICY = (
    f"default-src 'none'; img-src data:; style-src {_policy_hash(STYLE)}; "
    f"script-src {_policy_hash(SCRIPT)}; base-uri 'none'; form-action 'none'"
)


def page(title: str, subtitle: str, sections: list[tuple[str, Html]]) -> str:
    """The whole document: ``sections`` of ``(heading, Html)``, styles and script inline."""
    for heading, content in sections:
        if not isinstance(content, Html):
            raise TypeError(
                f"section {heading!r}: content must be Html from report_html's builders, got "
                f"{type(content).__name__} (text would be markup)"
            )
    stamp = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    body = fragment(
        element("section", element("h2", h), content, id=_anchor(h)) for h, content in sections
    )
    links = [element("a", h, href="#" + _anchor(h)) for h, _ in sections]
    toc = element("nav", [[" · ", a] if i else a for i, a in enumerate(links)])
    heading = element("h1", title)
    meta = element("p", f"{subtitle} · generated {stamp}", class_="meta")
    return (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<meta http-equiv="Content-Security-Policy" content="{POLICY}">'
        f"<title>{esc(title)}</title><style>{STYLE}</style></head><body>"
        f"{heading.markup}{meta.markup}{toc.markup}{body.markup}"
        f"<script>{SCRIPT}</script></body></html>"
    )


def _anchor(heading: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in heading.lower()).strip("-")
