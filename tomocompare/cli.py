"""``tomocompare SUBCOMMAND``: a thin command line over the library.

Each subcommand lives in ``tomocompare/commands/<name>.py`` and provides
``register(subparsers)``, which adds its parser and sets ``func`` to a function
``run(args) -> int``. The command parses, calls one library function and writes.
Bad input ends with one line ``tomocompare: error: ...`` and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

from analysis import InputError

__all__ = ["main", "build_parser"]

#: Subcommands in the order ``--help`` lists them.
COMMANDS = ("voxelize", "segment", "profile", "simulate", "report", "phase_diagram", "validate_model", "demo", "bench")


class RunError(RuntimeError):
    """A run that failed after its input was accepted (e.g. a simulation that blew up): exit code 1."""


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="tomocompare",
        description="DEM simulations of facetted particles next to X-ray holo-tomography: "
                    "simulate, voxelize, segment, profile, report.")
    parser.add_argument("--version", action="version", version=f"tomocompare {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="SUBCOMMAND", required=True)
    for name in COMMANDS:
        module = f"tomocompare.commands.{name}"
        if importlib.util.find_spec(module) is not None:  # a stage not built yet is simply not listed
            importlib.import_module(module).register(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``tomocompare`` command; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"tomocompare {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except RunError as exc:
        print(f"tomocompare {args.command}: failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"tomocompare {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
