"""Study Fig. 5: dynamics — snapshots coloured by network, engulfed fraction, percolation, density time-lapse.

Command (reduced box, a few minutes on 2 cores)::

    python examples/fig5_dynamics.py -o out/fig5

simulates ``platelets-18-15`` and ``platelets-18-25`` in a 24 × 30 × 24 µm³ box, measures every frame
(:func:`tomocompare.profile.measure_trajectory`) and draws: five snapshots coloured by percolating
network (5a–e), the engulfed fraction of the initial particles vs time for both velocities (5f), the
fraction in the largest network vs interface position Δ (5g) and the density-profile time-lapse (5h).

Paper size: ``--paper`` uses the presets' 50 × 100 × 50 µm³ box and adds the 10 vol.% runs
(``platelets-10-{15,25,40}``, ``platelets-18-40``): complete percolation near Δ ≈ 17 µm for both
structures; more engulfment with higher velocity or volume fraction.
"""

from __future__ import annotations

import numpy as np

import sim
from _common import parser, reduced
from tomocompare import _figures, _render
from tomocompare.profile import measure, measure_trajectory


def main():
    args = parser(__doc__, "out/fig5").parse_args()
    out = args.output
    names = ["platelets-18-15", "platelets-18-25"]
    if args.paper:
        names += ["platelets-18-40", "platelets-10-15", "platelets-10-25", "platelets-10-40"]
    eng, perc = [], []
    for name in names:
        scene = sim.preset(name)
        if not args.paper:
            scene = reduced(scene)
        res = sim.run(scene, out / name, n_procs=args.n_procs)
        tl = measure_trajectory(out / name)
        label = f"{name}: {scene.front_speed_um_s:g} µm/s"
        eng.append({"label": label, "time_s": tl["time_s"], "engulfed_fraction": tl["engulfed_fraction"]})
        perc.append({"label": label, "interface_position_um": tl["interface_position_um"],
                     "largest_network_fraction": tl["largest_network_fraction"]})
        xi = np.array([p["reduced_position"] for p in tl["profiles"]])
        dens = np.array([p["density"] for p in tl["profiles"]])
        _figures.density_timelapse_figure(xi, dens, tl["time_s"], out / f"fig5h_{name}.png",
                                          title=f"density time-lapse (Fig. 5h), {label}")
        traj = res.trajectory()
        for k, i in enumerate(np.unique(np.linspace(0, traj.n_frames - 1, 5).round().astype(int))):
            frame = traj.frame(int(i))
            r = measure(frame, orientation=False)
            _render.render_particles(frame, out / f"fig5{'abcde'[k]}_{name}.png", color_by="network",
                                     scalars=r.network_labels,
                                     fronts_um=(frame.meta.get("front_lo_um"), frame.meta.get("front_hi_um")),
                                     title=f"t = {frame.meta.get('time_s', 0):.2f} s")
    _figures.engulfed_figure(eng, out / "fig5f_engulfed.png")
    _figures.percolation_figure(perc, out / "fig5g_percolation.png")
    print(f"figures in {out.resolve()}")


if __name__ == "__main__":
    main()
