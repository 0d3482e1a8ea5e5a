"""One progress display for every long loop, on stderr.

* On a terminal (stderr is a tty): a tqdm bar with ETA.
* Otherwise (a log file, a pipe, a batch job): at most one plain line every
  :data:`LOG_INTERVAL_S` seconds, ``desc: 3/10 slab (30%), 12 s, ETA 28 s``, no carriage
  returns or escape codes; nothing at all for a loop shorter than that.
* Nothing when ``TOMOCOMPARE_PROGRESS=0`` (the command line's ``--quiet`` sets it; the
  tests set it) or ``TQDM_DISABLE`` is set to a true value.
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["progress", "progress_enabled", "LOG_INTERVAL_S"]

#: Seconds between two progress lines when stderr is not a terminal.
LOG_INTERVAL_S = 10.0


def progress_enabled() -> bool:
    """False when ``TOMOCOMPARE_PROGRESS=0`` or ``TQDM_DISABLE`` (1/true/yes) is set."""
    if os.environ.get("TOMOCOMPARE_PROGRESS", "1").strip() == "0":
        return False
    return os.environ.get("TQDM_DISABLE", "").strip().lower() not in ("1", "true", "yes", "on")


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class _LogProgress:
    """The subset of tqdm's interface the code uses, printing plain lines at a bounded rate."""

    def __init__(self, iterable=None, *, total=None, desc=None, unit="it", disable=False, interval=None):
        self.iterable = iterable
        if total is None and iterable is not None:
            try:
                total = len(iterable)
            except TypeError:
                total = None
        self.total, self.desc, self.unit, self.disable = total, desc or "progress", unit, disable
        self.n = 0
        self.interval = LOG_INTERVAL_S if interval is None else float(interval)
        self.t0 = self._last = time.monotonic()
        self._printed = False

    def __iter__(self):
        if self.iterable is None:
            return
        for item in self.iterable:
            yield item
            self.update(1)
        self.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def _line(self, now) -> str:
        elapsed = now - self.t0
        text = f"{self.desc}: {self.n}"
        if self.total:
            text += f"/{self.total} {self.unit} ({100.0 * self.n / self.total:.0f}%), {elapsed:.0f} s"
            if 0 < self.n < self.total:
                text += f", ETA {elapsed * (self.total - self.n) / self.n:.0f} s"
        else:
            text += f" {self.unit}, {elapsed:.0f} s"
        return text

    def update(self, n=1):
        self.n += n
        now = time.monotonic()
        if not self.disable and now - self._last >= self.interval:
            self._last = now
            self._printed = True
            print(self._line(now), file=sys.stderr, flush=True)

    def set_description(self, desc=None, refresh=True):
        self.desc = desc or self.desc

    def set_postfix(self, *args, **kwargs):
        pass

    def set_postfix_str(self, s="", refresh=True):
        pass

    def refresh(self):
        pass

    def close(self):
        if self._printed and not self.disable:  # a loop that said it was running says when it ended
            self._printed = False
            print(self._line(time.monotonic()) + " done", file=sys.stderr, flush=True)
        self.disable = True


def progress(iterable=None, *, total=None, desc: str | None = None, unit: str = "it", disable=None, **kwargs):
    """Wrap ``iterable`` (or count ``update()`` calls up to ``total``) with progress on stderr.

    Parameters
    ----------
    iterable : iterable, optional
    total : int, optional
        Number of steps when it cannot be taken from ``len(iterable)``.
    desc, unit : str
        What is counted, e.g. ``desc="voxelize", unit="slab"``.
    disable : bool, optional
        True hides it; None (default) follows :func:`progress_enabled`.

    Returns
    -------
    tqdm or a plain-line logger
        Both iterate like ``iterable`` and offer ``update(n)``, ``set_description``, ``set_postfix[_str]``
        and ``close()``.
    """
    off = (not progress_enabled()) if disable is None else bool(disable)
    if off or not _isatty(sys.stderr):
        return _LogProgress(iterable, total=total, desc=desc, unit=unit, disable=off)
    from tqdm.auto import tqdm

    return tqdm(iterable, total=total, desc=desc, unit=unit, disable=False, leave=False,
                dynamic_ncols=True, file=sys.stderr, **kwargs)
