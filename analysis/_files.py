"""Writing outputs safely: the one mechanism every writer and command uses.

Rules (each one guards against losing data):

* A file is written to a temporary name beside its target and renamed onto it only when
  complete; on any error (and on SIGTERM, which the command line turns into ``SystemExit``)
  the temporary is removed and the target is untouched.
* An existing directory is never replaced by a file, and a folder output (a zarr store, a
  report) replaces an existing directory only when that directory is an earlier output of the
  same kind (it holds the :data:`MARKER` file naming the kind) or is empty. The old folder is
  renamed aside first, the new one renamed into place, then the old one deleted: there is never
  a moment without an output.
* :func:`output_set` declares a command's outputs and inputs before any work: outputs that are
  (or would wipe) an input, unwritable or missing parent folders and directories in the way are
  refused with one :class:`InputError` naming the option. Inside it, writes to the declared
  outputs are staged and all committed together when every one succeeded.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from ._errors import InputError

__all__ = ["atomic_path", "output_set", "check_output", "current_path", "Output", "split_dataset_path", "MARKER"]

#: File inside every folder output naming its kind (``zarr``, ``report``, ...).
MARKER = ".tomocompare-output"

#: Folder outputs written before the marker existed, recognised by the file they always hold.
_LEGACY = {"report": "report.json"}

_CONTAINER = "container"  # a folder outputs are written into (e.g. ``--plot DIR``), never replaced


def split_dataset_path(path) -> tuple[Path, str | None]:
    """Split ``file.h5:/group/data`` into the file and the key inside it (``None`` if absent).

    Recognises ``.h5:``, ``.hdf5:`` and ``.zarr:``; any other path is returned whole.
    """
    text = str(path)
    for ext in (".h5:", ".hdf5:", ".zarr:"):
        i = text.lower().find(ext)
        if i >= 0:
            j = i + len(ext) - 1
            return Path(text[:j]), text[j + 1:] or None
    return Path(text), None


@dataclass(frozen=True)
class Output:
    """One declared output of a command.

    Parameters
    ----------
    option : str
        The option that names it (``-o``, ``--json``), used in error messages.
    path : str or Path
        The output; ``file.h5:/key`` names the file ``file.h5``.
    kind : str
        ``"file"`` (default); ``"container"`` for a folder that outputs are written into and that
        is created when missing but never replaced; any other word (``"zarr"``, ``"report"``) for a
        folder output replaced whole, recognised by its :data:`MARKER`.
    """

    option: str
    path: object
    kind: str = "file"


class _Session:
    """State of one open :func:`output_set`: declared outputs, inputs, staged commits."""

    def __init__(self, outputs, inputs):
        self.outputs = outputs          # resolved path → Output
        self.inputs = inputs            # resolved input paths
        self.pending: list[tuple[Path, Path, str | None]] = []  # (tmp, target, folder kind or None)

    def declared(self, target: Path) -> bool:
        if target in self.outputs:
            return self.outputs[target].kind != _CONTAINER
        return any(o.kind == _CONTAINER and target.parent == p for p, o in self.outputs.items())

    def pending_tmp(self, target: Path):
        for i, (tmp, t, _) in enumerate(self.pending):
            if t == target:
                return i, tmp
        return None, None


_SESSION: contextvars.ContextVar[_Session | None] = contextvars.ContextVar("tomocompare_output_set", default=None)


def _resolve(path) -> Path:
    return Path(os.path.abspath(os.path.realpath(Path(path).expanduser())))


def _same(a: Path, b: Path) -> bool:
    if a == b:
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _inside(inner: Path, outer: Path) -> bool:
    return inner != outer and outer in inner.parents


def _is_output_of(path: Path, kind: str) -> bool:
    """True when the folder ``path`` is empty or an earlier output of ``kind``."""
    marker = path / MARKER
    try:
        if marker.is_file():
            return marker.read_text().strip() == kind
        if kind in _LEGACY and (path / _LEGACY[kind]).is_file():
            return True
        return not any(path.iterdir())
    except OSError:
        return False


def _check_target(path: Path, kind: str | None, where: str | None = None, inputs=()) -> None:
    """Refuse a target that is an input, holds an input, or is a directory that may not be replaced."""
    where = where or str(path)
    for inp in inputs:
        if _same(path, inp):
            raise InputError(f"{where}: is an input of this command, not overwritten")
        if _inside(inp, path):
            raise InputError(f"{where}: holds the input {inp}, not replaced")
    if path.is_dir() and not path.is_symlink():
        if kind is None:
            raise InputError(f"{where}: is a directory, not replaced")
        if kind != _CONTAINER and not _is_output_of(path, kind):
            raise InputError(f"{where}: is a directory that is not an earlier {kind} output "
                             f"(no {MARKER} file), not replaced")
    elif path.exists() and kind not in (None,):
        raise InputError(f"{where}: is a file, not replaced by a folder")


def _check_writable(folder: Path, where: str) -> None:
    """The folder exists, is a directory and accepts a new file (tried, not guessed from permissions)."""
    if not folder.exists():
        raise InputError(f"{where}: output folder {folder} does not exist")
    if not folder.is_dir():
        raise InputError(f"{where}: {folder} is not a directory")
    try:
        fd, name = tempfile.mkstemp(prefix=".tomocompare-write-test.", dir=folder)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        raise InputError(f"{where}: cannot create a file in the output folder {folder} ({exc.strerror})") from None


def check_output(path, *, kind: str = "file", option: str | None = None, inputs=()) -> Path:
    """Check now, before any work, that ``path`` may be written as an output; return it resolved.

    Parameters
    ----------
    path : str or Path
        The output (``file.h5:/key`` names ``file.h5``).
    kind : str
        ``"file"``, ``"container"`` or a folder output's kind (see :class:`Output`).
    option : str, optional
        The option that named it, for the message.
    inputs : iterable of str or Path
        The command's inputs, which it must neither be nor hold.

    Raises
    ------
    InputError
        It is an input or holds one, a directory in the way, or its folder is missing or not writable.
    """
    file, _ = split_dataset_path(path)
    target = _resolve(file)
    where = f"{option} {file}" if option else str(file)
    inputs = [_resolve(split_dataset_path(p)[0]) for p in inputs if p is not None]
    _check_target(target, None if kind == "file" else kind, where, inputs)
    _check_writable(target if kind == _CONTAINER and target.is_dir() else target.parent, where)
    return target


@contextlib.contextmanager
def output_set(outputs, *, inputs=()):
    """Declare a command's outputs and inputs; validate them now, commit the outputs together.

    Before the body runs, every output is checked: not an input, not a folder holding an input,
    not an existing directory in the way (see the module rules), its parent folder exists and is
    writable; two outputs may not name the same file. Inside the body, :func:`atomic_path` writes to
    a declared output (or into a declared container) are staged; on success all are renamed into
    place, on any error (``KeyboardInterrupt`` and ``SystemExit`` included) all staged temporaries
    are removed and nothing is written.

    Parameters
    ----------
    outputs : iterable of Output or (option, path[, kind]) tuples
        Entries whose path is None are skipped.
    inputs : iterable of str or Path
        The command's input files and folders (``file.h5:/key`` names ``file.h5``).

    Raises
    ------
    InputError
        One line naming the option, the path and what is wrong.
    """
    outs: dict[Path, Output] = {}
    ins = [_resolve(split_dataset_path(p)[0]) for p in inputs if p is not None]
    for o in outputs:
        o = o if isinstance(o, Output) else Output(*o)
        if o.path is None:
            continue
        target = check_output(o.path, kind=o.kind, option=o.option, inputs=ins)
        key = split_dataset_path(o.path)[1]
        if target in outs and not (o.kind == outs[target].kind == _CONTAINER):
            other = outs[target]
            if key is None or split_dataset_path(other.path)[1] in (None, key):  # two datasets of one file are fine
                raise InputError(f"{o.option} {o.path}: names the same output as {other.option}")
        outs.setdefault(target, o)
    session = _Session(outs, ins)
    token = _SESSION.set(session)
    try:
        yield session
    except BaseException:
        _SESSION.reset(token)
        for tmp, _, _ in session.pending:
            _remove(tmp)
        raise
    _SESSION.reset(token)
    try:
        for tmp, target, kind in session.pending:
            _commit(tmp, target, kind)
    except BaseException:
        for tmp, _, _ in session.pending:
            _remove(tmp)
        raise


def _remove(tmp: Path) -> None:
    if tmp.is_dir() and not tmp.is_symlink():
        shutil.rmtree(tmp, ignore_errors=True)
    elif tmp.exists() or tmp.is_symlink():
        tmp.unlink(missing_ok=True)


def _commit(tmp: Path, path: Path, kind: str | None) -> None:
    """Rename ``tmp`` onto ``path``; a folder replaces an earlier one by rename-aside, rename, delete."""
    if not tmp.exists():
        return  # already committed (or the writer produced nothing)
    path.parent.mkdir(parents=True, exist_ok=True)
    if kind is None:
        os.replace(tmp, path)
        return
    (tmp / MARKER).write_text(kind + "\n")
    if not path.exists():
        os.rename(tmp, path)
        return
    aside = Path(tempfile.mkdtemp(prefix=f".{path.name}.old.", dir=path.parent))
    os.rename(path, aside / path.name)
    try:
        os.rename(tmp, path)
    except BaseException:
        os.rename(aside / path.name, path)
        aside.rmdir()
        raise
    shutil.rmtree(aside, ignore_errors=True)


def current_path(path) -> Path:
    """Where the content written to ``path`` is now: its staged temporary inside an :func:`output_set`
    that has not committed yet, else ``path`` itself (for code that reads back what it wrote)."""
    session = _SESSION.get()
    if session is not None:
        _, tmp = session.pending_tmp(_resolve(path))
        if tmp is not None:
            return tmp
    return Path(path)


def _nearest_existing(folder: Path) -> Path:
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return folder


@contextlib.contextmanager
def atomic_path(path, *, directory: bool = False, kind: str | None = None, keep: bool = False):
    """Yield a temporary path beside ``path``; move it onto ``path`` when the block succeeds.

    On any exception the temporary file (or folder) is removed and ``path`` is untouched: no
    half-written output. Inside an :func:`output_set` that declares ``path``, the move waits until
    every declared output has been written.

    Parameters
    ----------
    path : str or Path
        Final destination. Missing parent folders are created when the output is committed.
    directory : bool
        Yield a temporary *folder* (zarr stores, reports) instead of a file name.
    kind : str, optional
        The folder output's kind (default ``"folder"``), written to its :data:`MARKER`; an existing
        directory at ``path`` is replaced only when it is empty or an earlier output of this kind.
    keep : bool
        Start the temporary file as a copy of the current ``path`` (HDF5 files that gain a dataset
        and keep the others).

    Raises
    ------
    InputError
        ``path`` is an existing directory that may not be replaced, or an input of the running command.
    """
    path = _resolve(path)
    session = _SESSION.get()
    folder_kind = (kind or "folder") if directory else None
    _check_target(path, folder_kind, inputs=session.inputs if session else ())
    staged = session is not None and session.declared(path)
    where = _nearest_existing(path.parent)
    suffix = "".join(path.suffixes)  # the temporary keeps the suffix: readers and writers pick formats by it
    if directory:
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.stem}.", suffix=f".tmp{suffix}", dir=where))
    else:
        fd, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{suffix}", dir=where)
        os.close(fd)
        tmp = Path(name)
        earlier = session.pending_tmp(path) if staged else (None, None)
        source = earlier[1] if earlier[1] is not None else path
        if keep and source.is_file():
            shutil.copyfile(source, tmp)
        else:
            tmp.unlink()  # writers create it themselves (some refuse an existing file)
        if earlier[0] is not None:  # a later write to the same staged file includes the earlier one
            _remove(session.pending.pop(earlier[0])[0])
    try:
        yield tmp
    except BaseException:
        _remove(tmp)
        raise
    if staged:
        session.pending.append((tmp, path, folder_kind))
        return
    try:
        _commit(tmp, path, folder_kind)
    except BaseException:
        _remove(tmp)
        raise
