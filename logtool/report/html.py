"""The report page: one self-contained HTML file (no script, no network, no server).

Figures are embedded as base64 PNG ``<img>`` elements (and written beside the
page as files by :mod:`logtool.report.build`); tables are plain HTML tables
whose cells hold the numbers as text, three decimals, so that the page can be
read back (``pandas.read_html``) and checked against the results files.
"""

from __future__ import annotations

import base64
import html
import math
import struct
from typing import Any, Iterable, Sequence

CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0;
       color: #222; background: #fafafa; line-height: 1.4; }
header { background: #1f3b57; color: white; padding: 14px 28px; }
header h1 { margin: 0; font-size: 1.45em; }
header p { margin: 4px 0 0 0; opacity: 0.85; font-size: 0.95em; }
nav { background: #e8edf2; padding: 6px 28px; font-size: 0.92em; }
nav a { margin-right: 16px; color: #1f3b57; }
nav a.page { font-weight: 600; }
main { padding: 8px 20px 28px 20px; max-width: 1300px; }
.figrow { display: flex; flex-wrap: wrap; gap: 8px; align-items: flex-start; }
.figrow figure { margin: 0; }
section { margin-top: 22px; }
h2 { border-bottom: 2px solid #1f3b57; padding-bottom: 3px; font-size: 1.25em; }
h3 { font-size: 1.05em; margin-bottom: 6px; }
table { border-collapse: collapse; margin: 8px 0 14px 0; font-size: 0.88em; background: white; }
caption { text-align: left; font-weight: 600; padding: 4px 0; }
th, td { border: 1px solid #ccd; padding: 3px 8px; text-align: right; }
td { white-space: nowrap; }
td.wrap { white-space: normal; min-width: 18em; }
.wide { overflow-x: auto; }
th { background: #eef1f5; }
td.text, th.text { text-align: left; }
figure { display: inline-block; margin: 6px 10px 10px 0; vertical-align: top;
         background: white; border: 1px solid #dde; padding: 4px; }
figcaption { font-size: 0.85em; color: #444; max-width: 640px; }
img { max-width: 100%; height: auto; }
.note { background: #fff6e0; border-left: 4px solid #e0a800; padding: 6px 10px; margin: 8px 0;
        font-size: 0.92em; }
.swatch { display: inline-block; width: 12px; height: 12px; border-radius: 2px;
          vertical-align: middle; margin-right: 4px; }
span.pass { color: #1a7f37; font-weight: 600; } span.warn { color: #9a6700; font-weight: 600; }
span.fail { color: #cf222e; font-weight: 600; }
footer { margin-top: 30px; padding: 12px 28px; background: #eef1f5; font-size: 0.82em; }
footer code, footer td { font-family: ui-monospace, Menlo, Consolas, monospace; }
"""


def esc(value: Any) -> str:
    return html.escape("" if value is None else str(value))


def fmt(value: Any, digits: int = 3) -> str:
    """A number as the tables show it: ``digits`` decimals, ``n/a`` when missing."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    try:
        f = float(value)
    except (TypeError, ValueError):
        return esc(value)
    if not math.isfinite(f):
        return "n/a"
    return f"{f:.{digits}f}"


def mean_sd(mean: float | None, sd: float | None, missing: int = 0, digits: int = 3) -> str:
    """``"mean ± sd"`` (``mean`` alone for one flight), ``(k n/a)`` when k flights lack it."""
    if mean is None:
        text = "n/a"
    elif sd is None:
        text = fmt(mean, digits)
    else:
        text = f"{fmt(mean, digits)} \u00b1 {fmt(sd, digits)}"
    if missing:
        text += f" ({missing} n/a)"
    return text


def table(headers: Sequence[str], rows: Iterable[Sequence[Any]], *, caption: str = "",
          table_id: str = "", text_columns: Sequence[int] = (0,),
          wrap_columns: Sequence[int] = ()) -> str:
    """An HTML table; cells are given already formatted (str) or are formatted by :func:`fmt`."""
    out = ['<div class="wide">' + (f'<table id="{esc(table_id)}">' if table_id else "<table>")]
    if caption:
        out.append(f"<caption>{esc(caption)}</caption>")
    out.append("<thead><tr>" + "".join(
        f'<th class="text">{esc(h)}</th>' if i in text_columns else f"<th>{esc(h)}</th>"
        for i, h in enumerate(headers)) + "</tr></thead><tbody>")
    for row in rows:
        cells = []
        for i, v in enumerate(row):
            text = v if isinstance(v, Raw) else (esc(v) if isinstance(v, str) else fmt(v))
            cls = " ".join(c for c, on in (("text", i in text_columns), ("wrap", i in wrap_columns)) if on)
            cls = f' class="{cls}"' if cls else ""
            cells.append(f"<td{cls}>{text}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</tbody></table></div>")
    return "\n".join(out)


class Raw(str):
    """Already-escaped HTML for a table cell."""


def swatch(colour: str, label: str) -> Raw:
    return Raw(f'<span class="swatch" style="background:{esc(colour)}"></span>{esc(label)}')


def figure(png: bytes, *, alt: str, caption: str = "", filename: str = "",
           width_px: int | None = None, prefix: str = "") -> str:
    """An embedded PNG figure with its caption and the name of its file beside the page.

    ``prefix`` reaches the report folder from the page (``"../"`` for a page in a sub-folder).
    """
    data = base64.b64encode(png).decode("ascii")
    # PNG header: width and height are the big-endian words at bytes 16-24; giving
    # them lets the browser lay the page out before the images decode, and keeps
    # a long caption from widening the figure.
    w, h = struct.unpack(">II", png[16:24]) if png[:8] == b"\x89PNG\r\n\x1a\n" else (None, None)
    if width_px and w:
        w, h = int(width_px), int(round(h * width_px / w))
    width = f' width="{w}" height="{h}"' if w else ""
    cap_style = f' style="max-width:{w}px"' if w else ""
    cap = caption if isinstance(caption, Raw) else esc(caption)
    if filename:
        cap += f' <a href="{esc(prefix)}figures/{esc(filename)}">{esc(filename)}</a>'
    return (f'<figure><img src="data:image/png;base64,{data}" alt="{esc(alt)}"{width}>'
            f"<figcaption{cap_style}>{cap}</figcaption></figure>")


def figrow(items) -> str:
    """Figures side by side, wrapping onto the next line when the window is narrow."""
    return '<div class="figrow">' + "\n".join(items) + "</div>"


def note(text: str) -> str:
    return f'<div class="note">{esc(text)}</div>'


def section(section_id: str, title: str, body: Sequence[str]) -> str:
    return f'<section id="{esc(section_id)}"><h2>{esc(title)}</h2>\n' + "\n".join(body) + "</section>"


def page(*, title: str, subtitle: str, sections: Sequence[tuple[str, str, str]],
         footer: str, head: str = "", links: Sequence[tuple[str, str]] = ()) -> str:
    """The whole page; ``sections`` is ``[(id, title, html), ...]`` in order.

    ``head``: more of the ``<head>`` (the page's BokehJS tags and its embed script,
    :mod:`logtool.report.interactive`); ``links``: ``[(href, label), ...]`` to the
    report's other pages, first in the navigation bar.
    """
    nav = " ".join([f'<a class="page" href="{esc(h)}">{esc(t)}</a>' for h, t in links]
                   + [f'<a href="#{esc(i)}">{esc(t)}</a>' for i, t, _ in sections])
    body = "\n".join(h for _, _, h in sections)
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
        # An empty icon keeps browsers from asking for /favicon.ico (a console error on file://).
        "<link rel=\"icon\" href=\"data:,\">"
        f"<title>{esc(title)}</title><style>{CSS}</style>{head}</head><body>\n"
        f"<header><h1>{esc(title)}</h1><p>{esc(subtitle)}</p></header>\n"
        f"<nav>{nav}</nav>\n<main>\n{body}\n</main>\n<footer>{footer}</footer>\n</body></html>\n"
    )
