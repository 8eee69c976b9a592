"""Self-contained HTML pages: tables, SVG value curves and embedded pictures, no network.

Everything a page needs is inside the one file — styles, the small script that sorts
tables and marks the page ready, SVG charts and PNG pictures as ``data:`` URIs — so a
report opens from a cluster's scratch folder, an e-mail or an air-gapped robot alike.
"""

import base64
import html
import json
import time

import cv2
import numpy as np

from jaxrisk.writers.pictures import hue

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


def esc(value) -> str:
    """``value`` as HTML text."""
    return html.escape(str(value), quote=True)


def number_cell(value, fmt: str = ".3f") -> str:
    """A table cell for a number (right-aligned, sortable by value; non-finite: —)."""
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return '<td class="num" data-value="">—</td>'
    if isinstance(value, bool | int | np.integer):
        return f'<td class="num" data-value="{int(value)}">{int(value)}</td>'
    return f'<td class="num" data-value="{float(value):.9g}">{format(float(value), fmt)}</td>'


def table(head, rows, *, sortable: bool = True, cls: str = "") -> str:
    """A table: ``head`` names, ``rows`` of cells (strings starting with ``<td`` are kept
    as they are — see :func:`number_cell` —, anything else is escaped text)."""
    classes = " ".join(c for c in ("sortable" if sortable else "", cls) if c)
    out = [f'<table class="{classes}"><thead><tr>']
    out += [f"<th>{esc(h)}</th>" for h in head]
    out.append("</tr></thead><tbody>")
    for row in rows:
        cells = [
            c if isinstance(c, str) and c.startswith("<td") else f"<td>{esc(c)}</td>" for c in row
        ]
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def curves_svg(
    series,
    *,
    title: str = "",
    width: int = 560,
    height: int = 170,
    y_range: tuple[float, float] = (0.0, 1.0),
    x_label: str = "frame",
    y_label: str = "risk",
) -> str:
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

    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'role="img" aria-label="{esc(title)}"><rect width="100%" height="100%" fill="#fff"/>',
        f'<text x="{left}" y="12">{esc(title)}</text>',
    ]
    for frac in (0.0, 0.5, 1.0):
        y = y0 + frac * (y1 - y0)
        out.append(
            f'<line x1="{left}" x2="{left + pw}" y1="{sy(y):.1f}" y2="{sy(y):.1f}" '
            'stroke="#e5e5e5"/>'
            f'<text x="{left - 4}" y="{sy(y) + 4:.1f}" text-anchor="end">{y:g}</text>'
        )
    for x in (x0, x1):
        out.append(f'<text x="{sx(x):.1f}" y="{top + ph + 12}" text-anchor="middle">{x:g}</text>')
    out.append(
        f'<text x="{left + pw / 2}" y="{height - 6}" text-anchor="middle">{esc(x_label)}</text>'
        f'<text x="10" y="{top + ph / 2}" transform="rotate(-90 10 {top + ph / 2})" '
        f'text-anchor="middle">{esc(y_label)}</text>'
    )
    for k, (label, xs, ys) in enumerate(series):
        r, g, b = hue(k)
        runs, run = [], []
        for x, y in zip(xs, ys, strict=True):
            if y is None or not np.isfinite(y):
                runs, run = runs + ([run] if run else []), []
            else:
                run.append(f"{sx(x):.1f},{sy(y):.1f}")
        runs += [run] if run else []
        for points in runs:
            out.append(
                f'<polyline class="curve" data-label="{esc(label)}" fill="none" '
                f'stroke="rgb({r},{g},{b})" stroke-width="1.6" points="{" ".join(points)}"/>'
            )
        lx = left + 6 + 130 * (k % 4)
        ly = top + 10 + 12 * (k // 4)
        out.append(
            f'<rect x="{lx}" y="{ly - 8}" width="10" height="3" fill="rgb({r},{g},{b})"/>'
            f'<text x="{lx + 14}" y="{ly - 4}">{esc(str(label)[:20])}</text>'
        )
    out.append("</svg>")
    return "".join(out)


def png_image(picture, alt: str, max_width: int = 320) -> str:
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
    return (
        f'<img alt="{esc(alt)}" width="{rgb.shape[1]}" height="{rgb.shape[0]}" '
        f'src="data:image/png;base64,{encoded}">'
    )


def pretty_json(doc) -> str:
    """``doc`` as indented JSON in a ``<pre>``."""
    return f"<pre>{esc(json.dumps(doc, indent=2, sort_keys=True, default=str))}</pre>"


def page(title: str, subtitle: str, sections: list[tuple[str, str]]) -> str:
    """The whole document: ``sections`` of ``(heading, html)``, styles and script inline."""
    stamp = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    body = "".join(
        f'<section id="{esc(_anchor(h))}"><h2>{esc(h)}</h2>{content}</section>'
        for h, content in sections
    )
    toc = " · ".join(f'<a href="#{esc(_anchor(h))}">{esc(h)}</a>' for h, _ in sections)
    return (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        '<meta http-equiv="Content-Security-Policy" content="default-src \'none\'; '
        "img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'\">"
        f"<title>{esc(title)}</title><style>{STYLE}</style></head><body>"
        f'<h1>{esc(title)}</h1><p class="meta">{esc(subtitle)} · generated {esc(stamp)}</p>'
        f"<nav>{toc}</nav>{body}<script>{SCRIPT}</script></body></html>"
    )


def _anchor(heading: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in heading.lower()).strip("-")
