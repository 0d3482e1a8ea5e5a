"""Self-contained HTML: every image embedded as a base64 data URI, no external resources.

The page opens offline from any folder (or as an e-mail attachment). A few lines
of inline script mark each image once the page has loaded: ``data-loaded="1"``
when it decoded (``naturalWidth > 0``), ``"0"`` otherwise, and the body gets
``data-images-total`` / ``data-images-bad``; headless browsers (the report
test) read these from the dumped DOM.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

from analysis import atomic_path

__all__ = ["html_page", "write_html", "data_uri"]

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:1.5em auto;max-width:1200px;
     color:#222;padding:0 1em}
h1{font-size:1.6em;margin-bottom:.2em} h2{font-size:1.25em;border-bottom:1px solid #ccc;padding-bottom:.2em;
     margin-top:1.6em}
figure{display:inline-block;margin:.5em;vertical-align:top;max-width:47%}
figure img{width:100%;height:auto;border:1px solid #ddd} figure.wide{max-width:96%}
figcaption{font-size:.85em;color:#555;max-width:560px}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}
td,th{border:1px solid #ccc;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#f3f3f3} td.num{text-align:right;font-variant-numeric:tabular-nums}
p.note{color:#555;font-size:.9em} pre{background:#f7f7f7;padding:.6em;overflow-x:auto;font-size:.8em}
"""

_CHECK_SCRIPT = """
window.addEventListener('load', function () {
  var imgs = document.images, bad = 0;
  for (var i = 0; i < imgs.length; i++) {
    var ok = imgs[i].complete && imgs[i].naturalWidth > 0;
    imgs[i].setAttribute('data-loaded', ok ? '1' : '0');
    if (!ok) bad++;
  }
  document.body.setAttribute('data-images-total', imgs.length);
  document.body.setAttribute('data-images-bad', bad);
});
"""

_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".svg": "image/svg+xml",
         ".gif": "image/gif"}


def data_uri(path) -> str:
    """``data:`` URI of an image file (type from its suffix)."""
    path = Path(path)
    mime = _MIME.get(path.suffix.lower(), "application/octet-stream")
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _cell(value) -> str:
    if isinstance(value, float):
        text = f"{value:.4g}"
        return f'<td class="num">{html.escape(text)}</td>'
    if isinstance(value, int) and not isinstance(value, bool):
        return f'<td class="num">{value}</td>'
    if value is None:
        return "<td>—</td>"
    return f"<td>{html.escape(str(value))}</td>"


def _table(rows, header=None) -> str:
    out = ["<table>"]
    if header:
        out.append("<tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header) + "</tr>")
    for row in rows:
        out.append("<tr>" + "".join(_cell(v) for v in row) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def html_page(title: str, sections, *, subtitle: str | None = None) -> str:
    """Build the page text.

    Parameters
    ----------
    title : str
    sections : list of dict
        Each with ``"title"`` and any of ``"text"`` (paragraph, plain text), ``"note"``,
        ``"table"`` (``{"header": [...], "rows": [[...], ...]}``), ``"images"``
        (list of ``(path, caption)`` or ``(path, caption, "wide")`` for a full-width figure; the file
        is embedded) and ``"pre"`` (preformatted text).

    Returns
    -------
    str
    """
    body = [f"<h1>{html.escape(title)}</h1>"]
    if subtitle:
        body.append(f'<p class="note">{html.escape(subtitle)}</p>')
    for sec in sections:
        body.append(f"<h2>{html.escape(sec['title'])}</h2>")
        if sec.get("text"):
            body.append(f"<p>{html.escape(sec['text'])}</p>")
        if sec.get("table"):
            body.append(_table(sec["table"]["rows"], sec["table"].get("header")))
        for path, caption, *flags in sec.get("images", ()):
            alt = html.escape(caption or Path(path).stem)
            cls = ' class="wide"' if "wide" in flags else ""
            body.append(f'<figure{cls}><img src="{data_uri(path)}" alt="{alt}" data-file="{html.escape(Path(path).name)}">'
                        f"<figcaption>{html.escape(caption or '')}</figcaption></figure>")
        if sec.get("note"):
            body.append(f'<p class="note">{html.escape(sec["note"])}</p>')
        if sec.get("pre"):
            body.append(f"<pre>{html.escape(sec['pre'])}</pre>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head>\n<body>\n"
            + "\n".join(body) + f"\n<script>{_CHECK_SCRIPT}</script>\n</body></html>\n")


def write_html(path, title: str, sections, *, subtitle: str | None = None) -> Path:
    """Write :func:`html_page` to ``path`` atomically; returns the path."""
    path = Path(path)
    text = html_page(title, sections, subtitle=subtitle)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def json_text(obj) -> str:
    """Pretty JSON of report data (numpy scalars and arrays converted, NaN → null)."""
    return json.dumps(_plain(obj), indent=2, allow_nan=False)


def _plain(obj):
    import math

    import numpy as np

    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_plain(v) for v in obj.tolist()]
    if isinstance(obj, np.generic):
        return _plain(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj
