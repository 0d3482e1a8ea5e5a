"""``python -m sim._worker RUN_DIR [--resume] [--max-steps N]``: one MPI rank of a run (launched by sim.run)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim._worker")
    ap.add_argument("run_dir")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--max-steps", type=int, default=None)
    a = ap.parse_args(argv)
    from ._lammps import SimulationError
    from ._run import execute

    try:
        execute(Path(a.run_dir), resume=a.resume, max_steps=a.max_steps)
    except SimulationError as exc:
        (Path(a.run_dir) / "error.json").write_text(json.dumps({"error": str(exc)}))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
