"""Benchmark of the report's particle meshes (tomocompare._render.particle_mesh) against a baseline.

    python benchmarks/bench_render.py --quick          # a few seconds
    python benchmarks/bench_render.py                  # 800 and 4000 platelets, 1000 cubes

The vectorised builder transforms one template per shape with numpy; the baseline builds one
``pyvista.Cylinder`` / ``pyvista.Cube`` per particle and merges them (what a straightforward
script does). Error: the mesh volume against the exact volume of the polygonal bodies (a platelet
drawn with an n-gon rim is the prism of volume π r² t · (n / 2π) sin(2π / n); cubes are exact).
Printed: time, error, baseline / this.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine, median_time, write_rows  # noqa: E402

os.environ.setdefault("TOMOCOMPARE_PROGRESS", "0")
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")


def table(shape, n, seed=0):
    import analysis

    rng = np.random.default_rng(seed)
    q = analysis.random_quaternions(rng, n)
    cols = {"shape": shape, "x": rng.uniform(0, 100, n), "y": rng.uniform(0, 50, n), "z": rng.uniform(0, 50, n),
            "radius": np.clip(rng.normal(4, 1, n), 1, None) if shape == "platelet" else np.full(n, 2.0)}
    if shape == "platelet":
        cols["thickness"] = np.ones(n)
    cols.update(qw=q[:, 0], qx=q[:, 1], qy=q[:, 2], qz=q[:, 3])
    return analysis.ParticleTable(cols)


def baseline(t, resolution):
    import pyvista as pv

    parts = []
    for c, rot, r, h, s in zip(t.centers_um, t.rotation_matrices, t["radius"], t["thickness"], t["shape"]):
        if s == "platelet":
            parts.append(pv.Cylinder(center=c, direction=rot[:, 2], radius=r, height=h, resolution=resolution))
        else:
            m = pv.Cube(center=(0, 0, 0), x_length=2 * r, y_length=2 * r, z_length=2 * r)
            mat = np.eye(4)
            mat[:3, :3], mat[:3, 3] = rot, c
            parts.append(m.transform(mat, inplace=False))
    return pv.merge(parts).triangulate()


def exact_polygonal(t, resolution):
    v = t.volumes_um3
    return float(np.where(t["shape"] == "platelet", v * resolution / (2 * np.pi) * np.sin(2 * np.pi / resolution),
                          v).sum())


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    from tomocompare._render import particle_mesh

    res = 24
    cases = [("platelet", 200)] if args.quick else [("platelet", 800), ("platelet", 4000), ("cube", 1000)]
    rows, lines = [], []
    for shape, n in cases:
        t = table(shape, n)
        exact = exact_polygonal(t, res)
        tv, mesh = median_time(lambda: particle_mesh(t, resolution=res), repeats=3)
        tb, base = median_time(lambda: baseline(t, res), repeats=1, warmup=0)
        ev = abs(mesh.volume - exact) / exact
        eb = abs(base.volume - exact) / exact
        print(f"{shape:8s} n={n:5d}  vectorised {tv:7.3f} s (volume error {ev:.1e})   per-particle + merge "
              f"{tb:7.3f} s (volume error {eb:.1e})   ratio {tb / tv:6.1f}x")
        lines.append(f"| {shape} | {n} | {tv:.3f} | {ev:.1e} | {tb:.3f} | {tb / tv:.1f}× |")
        rows.append({"stage": "render", "case": f"{shape} mesh", "setting": f"n={n}", "time_s": tv, "error": ev,
                     "error_metric": "relative mesh volume error", "baseline_time_s": tb, "ratio": tb / tv})
    write_rows(rows, args.json)
    m = machine()
    cmd = "python benchmarks/bench_render.py" + (" --quick" if args.quick else "")
    page = ["# render — particle meshes for the 3D renderings", "",
            f"Command: `{cmd}`. Machine: {m['cores']} cores, {m['cpu']}, commit {m['commit']}. "
            "Vectorised mesh builder against one pyvista shape per particle merged (the baseline), same run; "
            "volume error against the exact polygonal volume.", "",
            "| shape | n | vectorised s | volume error | per-particle s | ratio |", "| --- | ---: | ---: | ---: | ---: | ---: |"]
    out = Path(__file__).parent / "results_render.md"
    out.with_suffix(".tmp").write_text("\n".join(page + lines) + "\n")
    out.with_suffix(".tmp").replace(out)


if __name__ == "__main__":
    main()
