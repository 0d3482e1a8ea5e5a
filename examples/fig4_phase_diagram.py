"""Study Fig. 4: phase diagram of the assemblies over particle size × front velocity.

Command (reduced grid and box, a few minutes on 2 cores)::

    python examples/fig4_phase_diagram.py -o out/fig4 [--scheduler tcp://host:8786]

sweeps mean platelet radius {2, 3} µm × front velocity {15, 40} µm/s on the ``small`` preset in a
16 µm box, one LAMMPS run per point as Dask tasks (LocalCluster unless ``--scheduler``), classifies
each wall (compact / sandwich / engulfed: > 30 % of the initial particles engulfed) and draws the
classes over an iso-density map of the wall density (``out/fig4/phase_diagram.png``). Rerunning
skips the finished points. The command-line equivalent on the ``small`` preset's own 24 µm box::

    tomocompare phase-diagram -o out/fig4-cli --radii 2,3 --velocities 15,40

Paper size: ``--paper`` sweeps radii 2–6 µm × velocities 7–40 µm/s at 10 and 18 vol.% on the
``platelets-18-15`` box of 50 × 100 × 50 µm³ (5 × 6 × 2 = 60 runs of 10–80 minutes each: a cluster job).
"""

from __future__ import annotations

import sim
from _common import parser, reduced
from tomocompare.phase_diagram import sweep


def main():
    p = parser(__doc__, "out/fig4")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    args = p.parse_args()
    if args.paper:
        base = sim.preset("platelets-18-15")
        grid = dict(radii_um=(2, 3, 4, 5, 6), velocities_um_s=(7, 10, 15, 25, 35, 40), volume_fractions=(0.10, 0.18))
    else:
        base = reduced(sim.preset("small"), box_um=(16.0, 16.0, 16.0), radius_sd_um=0.5)
        grid = dict(radii_um=(2.0, 3.0), velocities_um_s=(15.0, 40.0))
    res = sweep(args.output, base=base, scheduler=args.scheduler, n_procs=args.n_procs, **grid)
    for point in res.points:
        print(f"{point['key']:>18}: {point['status']:>6} {point.get('structure') or point.get('error')}"
              f"  max density {point.get('max_density')}")
    print(f"phase diagram: {res.figure.resolve()}")


if __name__ == "__main__":
    main()
