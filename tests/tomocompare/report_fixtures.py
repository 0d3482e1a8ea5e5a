"""Shared, expensive inputs of the report / demo tests: built once per test session.

Imported by test_report.py and test_demo.py (pytest puts this folder on ``sys.path``); each of
them wraps :func:`quick_demo` in a session-scoped fixture, and the cache here makes the LAMMPS run
happen once for both files.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

_CACHE: dict = {}


def quick_demo(tmp_path_factory):
    """The ``--quick`` demo, run once: a small LAMMPS run, its synthetic stack and the report."""
    if "demo" not in _CACHE:
        from tomocompare.demo import run_demo

        out = tmp_path_factory.mktemp("quick_demo") / "demo"
        _CACHE["demo"] = run_demo(out, quick=True, log=lambda *a: None)
    return _CACHE["demo"]


def chromium_binary() -> str | None:
    """Debian's ``chromium`` (or another Chrome) on PATH, else None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


def browser_image_check(html: Path, profile_dir: Path) -> dict:
    """Load ``html`` in headless Chromium and read back what the page's check script marked.

    Returns
    -------
    dict
        ``total`` and ``bad`` (body attributes set on load), ``loaded`` (list of the
        ``data-loaded`` flags of every <img>), ``files`` (their ``data-file`` names) and ``dom``.
    """
    exe = chromium_binary()
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-extensions",
           f"--user-data-dir={profile_dir}", "--virtual-time-budget=10000", "--dump-dom", html.resolve().as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    dom = proc.stdout
    body = re.search(r"<body([^>]*)>", dom)
    attrs = dict(re.findall(r'(data-images-\w+)="(\d+)"', body.group(1))) if body else {}
    imgs = re.findall(r"<img\b[^>]*>", dom)
    loaded = [re.search(r'data-loaded="(\d)"', tag).group(1) if 'data-loaded="' in tag else None for tag in imgs]
    files = [re.search(r'data-file="([^"]*)"', tag).group(1) if "data-file=" in tag else None for tag in imgs]
    return {"total": int(attrs.get("data-images-total", -1)), "bad": int(attrs.get("data-images-bad", -1)),
            "loaded": loaded, "files": files, "dom": dom, "returncode": proc.returncode, "stderr": proc.stderr}


def browser_layout(html: Path, profile_dir: Path, *, window=(1280, 800), screenshot: Path | None = None) -> dict:
    """Load ``html`` in headless Chromium with a ``window`` (width, height) and read back the layout
    the page's check script wrote onto <body>: ``viewport-width`` / ``-height`` and, for every
    element with ``data-measure="NAME"``, ``NAME-top`` / ``-bottom`` / ``-left`` / ``-right`` (CSS px,
    relative to the top of the page as first shown: no scrolling). ``screenshot``: also write a PNG
    of that first screen (for a person to look at)."""
    exe = chromium_binary()
    common = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--no-first-run",
              "--disable-extensions", "--disable-background-networking", "--disable-component-update",
              "--disable-sync", f"--user-data-dir={profile_dir}", f"--window-size={window[0]},{window[1]}"]
    proc = subprocess.run(common + ["--virtual-time-budget=10000", "--dump-dom", html.resolve().as_uri()],
                          capture_output=True, text=True, timeout=120)
    body = re.search(r"<body([^>]*)>", proc.stdout)
    attrs = {k: int(v) for k, v in re.findall(r'data-([a-z]+-(?:width|height|top|bottom|left|right))="(-?\d+)"',
                                              body.group(1))} if body else {}
    if screenshot is not None:
        subprocess.run(common + [f"--screenshot={screenshot}", html.resolve().as_uri()], capture_output=True,
                       text=True, timeout=120)
    return {"attrs": attrs, "returncode": proc.returncode, "stderr": proc.stderr}
