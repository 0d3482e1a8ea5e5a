"""The command line front: help lists the subcommands, bad input is one line and exit 2."""

import subprocess
import sys

from tomocompare.cli import build_parser


def test_help_lists_every_built_subcommand(capsys):
    parser = build_parser()
    text = parser.format_help()
    for action in parser._subparsers._group_actions:
        for name in action.choices:
            assert name in text


def test_unknown_subcommand_exits_2():
    proc = subprocess.run([sys.executable, "-m", "tomocompare.cli", "frobnicate"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "invalid choice" in proc.stderr
