"""One progress bar for every long loop (tqdm on stderr, silent when asked)."""

from __future__ import annotations

import os

from tqdm.auto import tqdm

__all__ = ["progress"]


def progress(iterable=None, *, total=None, desc: str | None = None, unit: str = "it", disable=None, **kwargs):
    """Wrap ``iterable`` in a progress bar with ETA.

    The bar is hidden when ``disable`` is true or when ``TOMOCOMPARE_PROGRESS=0``
    is set in the environment (tests set it), and shown otherwise.
    """
    if disable is None:
        disable = os.environ.get("TOMOCOMPARE_PROGRESS", "1") == "0"
    return tqdm(iterable, total=total, desc=desc, unit=unit, disable=disable, leave=False,
                dynamic_ncols=True, **kwargs)
