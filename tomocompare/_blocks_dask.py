"""The same block plan on a Dask cluster: ``--scheduler ADDRESS`` of voxelize, segment and profile.

:func:`map_blocks` applies a picklable function to each item of a block plan, here (``scheduler``
None) or on the workers of an existing ``dask.distributed`` scheduler, and yields the results in
the plan's order, so that what is done with them (written, merged, accumulated) is the same in
both cases and the outputs are identical bit for bit. Work items name their input by a path or
a picklable lazy array (:class:`tomocompare._diskarray.FileArray`, zarr, HDF5 through dask): the
workers read their blocks themselves; at most ``window`` results are in flight, so the client's
memory stays bounded.
"""

from __future__ import annotations

import contextlib
import os
from collections import deque

__all__ = ["map_blocks", "client_for", "check_shippable", "LOCAL_THREADS"]

#: Threads of :func:`map_blocks` where a stage runs GIL-releasing block work here (the machine's cores, at most 2).
LOCAL_THREADS = max(1, min(2, os.cpu_count() or 1))


@contextlib.contextmanager
def client_for(scheduler):
    """A ``dask.distributed.Client`` connected to ``scheduler`` (None: yields None)."""
    if scheduler is None:
        yield None
        return
    from distributed import Client

    from analysis import InputError

    try:
        client = Client(scheduler, timeout="20s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"cannot reach the Dask scheduler {scheduler!r} ({type(exc).__name__}: {exc})") from None
    try:
        yield client
    finally:
        client.close()


def map_blocks(fn, items, *, client=None, window: int = 4, args=(), threads: int = 1):
    """Yield ``fn(*args, item)`` for each item, in order; on ``client``'s workers when given, else here on
    ``threads`` threads.

    Parameters
    ----------
    fn : callable
        Picklable (a module-level function or a ``functools.partial`` of one) when ``client`` is given.
    items : iterable
    client : dask.distributed.Client, optional
    window : int
        Most results computed ahead of the one yielded (bounds the memory of the client).
    args : tuple
        Leading arguments; futures among them (``client.scatter`` of a numpy array) reach the
        workers as their values.
    threads : int
        Without ``client``: threads computing ahead (for functions that release the GIL, such as
        ``scipy.ndimage.label``; not for numba ``parallel`` kernels, which must not run in two threads
        at once). The results and their order are the same.
    """
    if client is None and threads <= 1:
        for item in items:
            yield fn(*args, item)
        return
    if client is None:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(threads) as pool:
            pending = deque()
            it = iter(items)
            for item in it:
                pending.append(pool.submit(fn, *args, item))
                if len(pending) >= window:
                    break
            while pending:
                result = pending.popleft().result()
                for item in it:
                    pending.append(pool.submit(fn, *args, item))
                    break
                yield result
        return
    pending = deque()
    it = iter(items)
    for item in it:
        pending.append(client.submit(fn, *args, item, pure=False))
        if len(pending) >= window:
            break
    while pending:
        fut = pending.popleft()
        result = fut.result()
        fut.release()
        for item in it:
            pending.append(client.submit(fn, *args, item, pure=False))
            break
        yield result


def check_shippable(data, *, source=None) -> None:
    """Refuse a stack the workers cannot read (an open HDF5 dataset does not pickle): one line, before any work."""
    import pickle

    import numpy as np

    from analysis import InputError

    if isinstance(data, np.ndarray):
        return
    try:
        pickle.dumps(data)
    except Exception:
        raise InputError("--scheduler needs a stack its workers can open themselves: TIFF or zarr (an HDF5 "
                         "dataset cannot be sent to them; convert it, or run without --scheduler)", file=source) from None
