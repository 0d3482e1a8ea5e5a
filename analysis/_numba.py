"""``njit`` for every kernel of the three packages: numba's, with an on-disk cache where one can be written.

``cache=True`` makes numba look for a writable cache folder (beside the source, then
``NUMBA_CACHE_DIR``, then the user's cache folder) when the kernel is *decorated*, that is at
import. A read-only install with no writable home has none, and numba then raises
``RuntimeError: cannot cache function ...``. Here such a kernel is compiled without the disk
cache instead (compiled at first call in each process, a few seconds): importing never fails.
"""

from __future__ import annotations

import numba

__all__ = ["njit"]


def njit(*args, **options):
    """``numba.njit(**options)``; with ``cache=True`` and no writable cache folder, the same without cache."""

    def decorate(func):
        try:
            return numba.njit(**options)(func)
        except RuntimeError as exc:
            if not options.get("cache") or "cannot cache" not in str(exc):
                raise
            return numba.njit(**{**options, "cache": False})(func)

    if args and callable(args[0]) and len(args) == 1 and not options:
        return decorate(args[0])
    return decorate
