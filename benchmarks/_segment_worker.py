"""Segment stacks with whatever ``tomocompare`` is first on ``PYTHONPATH`` (a baseline commit's tree), for a
benchmark that compares it with this checkout in the same run (benchmarks/bench_roundtrip.py --baseline-commit).

Protocol, one JSON object a line: stdin ``{"npz": PATH, "shape": "platelet"|"cube", "out": CSV}``, where the npz
holds ``data`` (z, y, x), ``voxel_size_um`` and ``origin_um``; stdout ``{"time_s", "n_merged", "warnings"}`` once
the table is written to ``out``. The numba kernels are compiled on a tiny stack before the first line is read.
"""

import json
import os
import sys
import time

os.environ.setdefault("TOMOCOMPARE_PROGRESS", "0")

import numpy as np  # noqa: E402

from analysis import ParticleTable, Volume, write_particles  # noqa: E402
from tomocompare.imaging import synthetic_tomogram  # noqa: E402
from tomocompare.segment import segment  # noqa: E402
from tomocompare.voxelize import voxelize  # noqa: E402


def warm_up():
    """Compile the numba kernels (cached on disk per source tree) on a T of two platelets: every step of the
    oriented separation runs, the junction split included, so that no timed stack pays for compiling."""
    t = ParticleTable({"shape": "platelet", "x": [1.5, 3.35], "y": [3.0, 3.0], "z": [3.0, 3.0], "radius": [2.0, 1.6],
                       "thickness": [0.5, 0.5], "nx": [1.0, 0.0], "ny": [0.0, 0.0], "nz": [0.0, 1.0]})
    img = synthetic_tomogram(voxelize(t, voxel_size=0.1, box_um=(0, 6, 0, 6, 0, 6), mode="fraction"),
                             psf_sigma_um=0.1, halo=0.3, noise_sigma=0.12, bit_depth=16, seed=0)
    segment(img, progress=False)
    segment(img, shape="cube", progress=False)


def main():
    warm_up()
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        job = json.loads(line)
        z = np.load(job["npz"])
        img = Volume(z["data"], tuple(z["voxel_size_um"]), tuple(z["origin_um"]), "grayscale", {})
        t0 = time.perf_counter()
        res = segment(img, shape=job["shape"], progress=False)
        dt = time.perf_counter() - t0
        write_particles(res.table, job["out"])
        print(json.dumps({"time_s": dt, "n_merged": res.meta.get("n_merged", 0),
                          "warnings": res.meta.get("warnings", [])}), flush=True)


if __name__ == "__main__":
    main()
