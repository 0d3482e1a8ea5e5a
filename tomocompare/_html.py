"""Self-contained HTML from jinja2 templates: every image embedded as a base64 data URI, no
external resources.

The templates are package data (``tomocompare/templates``): ``page.html.j2`` (title, sections of
text, tables and figures), ``report.html.j2`` (extends it with the report's verdict block),
``page.css`` and ``check.js``. The page opens offline from any folder (or as an e-mail attachment).
The inline script marks each image once the page has loaded: ``data-loaded="1"`` when it decoded
(``naturalWidth > 0``), ``"0"`` otherwise, and the body gets ``data-images-total`` /
``data-images-bad``, the viewport size (``data-viewport-width`` / ``-height``) and, for every element
with a ``data-measure`` name, its box in CSS pixels (``data-NAME-top`` / ``-bottom`` / ``-left`` /
``-right``); headless browsers (the report test) read these from the dumped DOM.
"""

from __future__ import annotations

import base64
import functools
import json
from pathlib import Path

from analysis import atomic_path

__all__ = ["html_page", "write_html", "data_uri", "json_text"]

_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".svg": "image/svg+xml",
         ".gif": "image/gif"}


def data_uri(path) -> str:
    """``data:`` URI of an image file (type from its suffix)."""
    path = Path(path)
    mime = _MIME.get(path.suffix.lower(), "application/octet-stream")
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _cell(value) -> dict:
    """A table cell for the template: ``text``, ``num`` (right-aligned figures), ``flag`` (shown beside)."""
    if isinstance(value, dict):
        return {"text": value.get("text"), "num": bool(value.get("num")), "flag": value.get("flag")}
    if isinstance(value, float):
        return {"text": f"{value:.4g}", "num": True, "flag": None}
    if isinstance(value, int) and not isinstance(value, bool):
        return {"text": str(value), "num": True, "flag": None}
    return {"text": None if value is None else str(value), "num": False, "flag": None}


@functools.lru_cache(maxsize=1)
def _environment():
    import jinja2

    env = jinja2.Environment(loader=jinja2.PackageLoader("tomocompare", "templates"),
                             autoescape=jinja2.select_autoescape(["html", "j2"]), trim_blocks=True,
                             lstrip_blocks=True, undefined=jinja2.StrictUndefined)
    env.filters["data_uri"] = data_uri
    env.filters["basename"] = lambda p: Path(p).name
    return env


def _section(sec: dict) -> dict:
    out = {"text": None, "note": None, "pre": None, "table": None, **sec}
    if sec.get("table"):
        out["table"] = {"header": sec["table"].get("header") or [],
                        "rows": [[_cell(v) for v in row] for row in sec["table"]["rows"]]}
    out["images"] = [{"path": path, "caption": caption or "", "alt": caption or Path(path).stem,
                      "wide": "wide" in flags} for path, caption, *flags in sec.get("images", ())]
    return out


def html_page(title: str, sections, *, subtitle: str | None = None, template: str = "page.html.j2",
              **context) -> str:
    """Build the page text from a jinja2 template of ``tomocompare/templates``.

    Parameters
    ----------
    title : str
    sections : list of dict
        Each with ``"title"`` and any of ``"text"`` (paragraph, plain text), ``"note"``,
        ``"table"`` (``{"header": [...], "rows": [[...], ...]}``; a cell is a value or
        ``{"text", "num", "flag"}``), ``"images"`` (list of ``(path, caption)`` or
        ``(path, caption, "wide")`` for a full-width figure; the file is embedded) and ``"pre"``
        (preformatted text).
    subtitle : str, optional
    template : str
        ``page.html.j2`` (these sections) or a template extending it (``report.html.j2``: a
        verdict block first, from ``verdict=``).
    **context
        More template variables.

    Returns
    -------
    str
    """
    return _environment().get_template(template).render(
        title=title, subtitle=subtitle, sections=[_section(s) for s in sections], **context)


def write_html(path, title: str, sections, *, subtitle: str | None = None, template: str = "page.html.j2",
               **context) -> Path:
    """Write :func:`html_page` to ``path`` atomically; returns the path."""
    path = Path(path)
    text = html_page(title, sections, subtitle=subtitle, template=template, **context)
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
