"""``tomocompare SUBCOMMAND``: a thin command line over the library.

Each subcommand lives in ``tomocompare/commands/<name>.py`` and provides
``register(subparsers)``, which adds its parser and sets ``func`` to a function
``run(args) -> int``. The command parses, calls one library function and writes.
Bad input (an option value, a file, an output in the way) ends with one line
``tomocompare SUBCOMMAND: error: ...`` on stderr and exit code 2; a run that fails after its input
was accepted ends with one line ``... failed: ...`` and exit code 1; SIGTERM and Ctrl-C remove
every temporary file before exiting (143 and 130). Every subcommand takes ``--quiet`` (no progress
output, as ``TOMOCOMPARE_PROGRESS=0``); set ``TOMOCOMPARE_TRACEBACK=1`` to see the traceback of an
unexpected error instead of its one-line summary.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import os
import re
import signal
import sys
import threading

from analysis import InputError

__all__ = ["main", "build_parser"]

#: Subcommands in the order ``--help`` lists them.
COMMANDS = ("voxelize", "segment", "profile", "simulate", "report", "phase_diagram", "validate_model", "demo", "bench")


class RunError(RuntimeError):
    """A run that failed after its input was accepted (e.g. a simulation that blew up): exit code 1."""


class Terminated(SystemExit):
    """Raised in the main thread on SIGTERM, so that every ``with`` block removes its temporaries."""


class _Parser(argparse.ArgumentParser):
    """Parse errors as one line ``tomocompare SUBCOMMAND: error: ...`` (no usage block), exit code 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {_one_line(message)}\n")


def _one_line(text) -> str:
    return re.sub(r"\s*\n\s*", " ", str(text)).strip()


def _signal_cause(exc):
    """The Terminated or KeyboardInterrupt an exception was raised from or during, else None."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, (Terminated, KeyboardInterrupt)):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = _Parser(
        prog="tomocompare",
        description="DEM simulations of facetted particles next to X-ray holo-tomography: "
                    "simulate, voxelize, segment, profile, report.")
    parser.add_argument("--version", action="version", version=f"tomocompare {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="SUBCOMMAND", required=True)
    for name in COMMANDS:
        module = f"tomocompare.commands.{name}"
        if importlib.util.find_spec(module) is not None:  # a stage not built yet is simply not listed
            importlib.import_module(module).register(sub)
    for sp in sub.choices.values():
        if "--quiet" not in sp._option_string_actions:
            sp.add_argument("--quiet", action="store_true",
                            help="no progress output (bars on a terminal, periodic lines in logs); "
                                 "the same as TOMOCOMPARE_PROGRESS=0")
    return parser


@contextlib.contextmanager
def _command_environment(quiet: bool):
    """SIGTERM → :class:`Terminated` in the main thread; ``--quiet`` → TOMOCOMPARE_PROGRESS=0 (restored after)."""
    old_env = os.environ.get("TOMOCOMPARE_PROGRESS")
    if quiet:
        os.environ["TOMOCOMPARE_PROGRESS"] = "0"  # also reaches worker processes
    old_handler = None
    main_thread = threading.current_thread() is threading.main_thread()
    if main_thread:
        def _terminate(signum, frame):
            raise Terminated(143)

        old_handler = signal.signal(signal.SIGTERM, _terminate)
    try:
        yield
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, old_handler if old_handler is not None else signal.SIG_DFL)
        if quiet:
            if old_env is None:
                os.environ.pop("TOMOCOMPARE_PROGRESS", None)
            else:
                os.environ["TOMOCOMPARE_PROGRESS"] = old_env


def main(argv=None) -> int:
    """Entry point of the ``tomocompare`` command; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a parse error already printed as one line
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    name = f"tomocompare {args.command}"
    try:
        with _command_environment(getattr(args, "quiet", False)):
            return int(args.func(args) or 0)
    except InputError as exc:
        print(f"{name}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except RunError as exc:
        print(f"{name}: failed: {_one_line(exc)}", file=sys.stderr)
        return 1
    except Terminated:
        print(f"{name}: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug or an environment failure: one line, the traceback on request
        cause = _signal_cause(exc)
        if cause is not None:  # a signal raised inside a compiled kernel comes back wrapped (SystemError)
            print(f"{name}: {'terminated' if isinstance(cause, Terminated) else 'interrupted'}", file=sys.stderr)
            return 143 if isinstance(cause, Terminated) else 130
        if os.environ.get("TOMOCOMPARE_TRACEBACK", "0") not in ("", "0"):
            raise
        what = "cannot read or write a file" if isinstance(exc, OSError) else "internal error"
        print(f"{name}: failed: {what}: {type(exc).__name__}: {_one_line(exc)} "
              "(TOMOCOMPARE_TRACEBACK=1 shows where)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
