"""Accuracy and speed of ``tomocompare.segment`` against ground truth, next to the plain scikit-image pipeline.

Ground truth: particle tables (isolated platelets and random packings from
``analysis.random_packing``; a dense aligned wall built here: platelets with normals ≈ x
stacked face to face with gaps of 0–0.1 µm and random in-plane offsets) voxelized in
fraction mode (``tomocompare.voxelize``) and rendered by the synthetic imaging model
(``tomocompare.imaging.synthetic_tomogram``: Gaussian PSF, phase halo, Gaussian noise,
16-bit).

Per scene and imaging setting, for ``segment(separation="oriented")`` (ours), for
``segment(separation="watershed")`` and for the plain scikit-image pipeline
(``threshold_otsu → distance_transform_edt → peak_local_max → watershed → regionprops``), in
the same run:

* detection precision / recall: a detection matches a true particle when its centroid is
  within half the true radius and its volume within 30 % (one-to-one, nearest first);
* median and 90th-percentile normal error (degrees, matched pairs), median relative radius
  and thickness error;
* volume-fraction error, relative: segmented solid voxels, and the grey-value (partial-volume)
  estimate of ``segment`` (``meta["volume_fraction_grey"]``), vs. the true mean fraction;
* wall time.

Usage::

    python benchmarks/bench_segment.py            # full sweep, denoise × noise, chunks, one 512³ speed run
    python benchmarks/bench_segment.py --quick    # one imaging setting, fewer settings, 256³ speed run

Writes benchmarks/results_segment.md (``--page``) and, with ``--json PATH``, the rows that
``tomocompare bench`` plots (time against 1 − F1 of detection).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

os.environ.setdefault("TOMOCOMPARE_PROGRESS", "0")

from analysis import ParticleTable, random_packing  # noqa: E402
from tomocompare.imaging import synthetic_tomogram  # noqa: E402
from tomocompare.segment import segment  # noqa: E402
from tomocompare.voxelize import voxelize  # noqa: E402

THICKNESS_UM = 1.0


# ------------------------------------------------------------------- scenes
def isolated_scene(box_edge_um, *, n, seed):
    box = (0.0, box_edge_um, 0.0, box_edge_um, 0.0, box_edge_um)
    return random_packing("platelet", box_um=box, n=n, radius_mean_um=4.0, radius_sd_um=1.0,
                          thickness_um=THICKNESS_UM, orientation="isotropic", min_gap_um=1.0, seed=seed), box


def random_scene(box_edge_um, *, volume_fraction, seed):
    box = (0.0, box_edge_um, 0.0, box_edge_um, 0.0, box_edge_um)
    return random_packing("platelet", box_um=box, volume_fraction=volume_fraction, radius_mean_um=4.0,
                          radius_sd_um=1.0, thickness_um=THICKNESS_UM, orientation="isotropic", min_gap_um=0.0,
                          seed=seed), box


def wall_scene(box_edge_um, *, seed, gap_max_um=0.1, offset_um=1.0, spread_deg=0.5, pitch_um=11.0):
    """Dense aligned wall: columns of platelets stacked face to face along x.

    Columns sit on a square (y, z) lattice of ``pitch_um``; in each column platelets follow
    each other along x with gaps uniform in [0, gap_max_um], in-plane offsets uniform in
    ±offset_um, radii N(4, 0.5) clipped to [3, 4.5] µm (so that neighbouring columns never
    overlap), normals x tilted by a Gaussian of sd spread_deg.
    """
    rng = np.random.default_rng(seed)
    rows = []
    margin = 0.6
    lo, hi = margin, box_edge_um - margin
    ys = np.arange(lo + pitch_um / 2, hi - pitch_um / 2 + 1e-9, pitch_um)
    for yc in ys:
        for zc in ys:
            x = lo
            while True:
                r = float(np.clip(rng.normal(4.0, 0.5), 3.0, 4.5))
                if x + THICKNESS_UM > hi:
                    break
                tilt = np.deg2rad(abs(rng.normal(0, spread_deg)))
                phi = rng.uniform(0, 2 * np.pi)
                n = np.array([np.cos(tilt), np.sin(tilt) * np.cos(phi), np.sin(tilt) * np.sin(phi)])
                dy, dz = rng.uniform(-offset_um, offset_um, 2)
                rows.append((x + THICKNESS_UM / 2, yc + dy, zc + dz, r, *n))
                x += THICKNESS_UM + rng.uniform(0.0, gap_max_um)
    a = np.array(rows)
    table = ParticleTable({"shape": "platelet", "x": a[:, 0], "y": a[:, 1], "z": a[:, 2], "radius": a[:, 3],
                           "thickness": np.full(len(a), THICKNESS_UM), "nx": a[:, 4], "ny": a[:, 5], "nz": a[:, 6]})
    return table, (0.0, box_edge_um, 0.0, box_edge_um, 0.0, box_edge_um)


def render(table, box, *, voxel_um, psf_um, halo, snr, seed):
    frac = voxelize(table, voxel_size=voxel_um, box_um=box, mode="fraction")
    noise = (0.8 - 0.2) / snr if np.isfinite(snr) else 0.0
    img = synthetic_tomogram(frac, psf_sigma_um=psf_um, halo=halo, noise_sigma=noise, bit_depth=16, seed=seed)
    return frac, img


# ------------------------------------------------------------------- pipelines
def skimage_pipeline(volume, *, min_distance_vox, sigma_vox=1.0, min_size=64):
    """The plain recipe: Gaussian → Otsu → EDT → peak_local_max → watershed → regionprops.

    The Gaussian prefilter (σ = 1 voxel) and the removal of objects below ``min_size`` voxels
    are what anyone does before Otsu on a noisy stack; without them the noise alone gives
    10⁵ regions at SNR 5. Seeds: maxima of the distance map ``min_distance_vox`` apart
    (half the platelet thickness: the best setting we found for this geometry).
    """
    from scipy import ndimage as ndi
    from skimage.feature import peak_local_max
    from skimage.filters import gaussian, threshold_otsu
    from skimage.measure import regionprops
    from skimage.morphology import remove_small_objects
    from skimage.segmentation import watershed

    img = gaussian(np.asarray(volume.data, np.float32), sigma=sigma_vox, preserve_range=True)
    mask = remove_small_objects(img > threshold_otsu(img), max_size=min_size - 1)
    dist = ndi.distance_transform_edt(mask, sampling=volume.voxel_size_um)
    cc, _ = ndi.label(mask)
    peaks = peak_local_max(dist, min_distance=min_distance_vox, labels=cc, exclude_border=False)
    markers = np.zeros(img.shape, np.int32)
    markers[tuple(peaks.T)] = np.arange(1, len(peaks) + 1)
    labels = watershed(-dist, markers, mask=mask)
    vs = np.asarray(volume.voxel_size_um)
    rows = []
    for rp in regionprops(labels, spacing=tuple(vs)):
        c = np.asarray(rp.centroid) + 0.5 * vs  # skimage's spaced centroid is index·spacing
        cov = rp.inertia_tensor  # µm², (z, y, x); normal = eigenvector of largest moment
        w, v = np.linalg.eigh(cov)
        n = v[:, 2][::-1]
        rows.append((c[2], c[1], c[0], rp.area, *n))
    a = np.array(rows).reshape(-1, 7)
    return {"centers": a[:, :3], "volumes": a[:, 3], "normals": a[:, 4:7], "radius": None, "thickness": None,
            "solid": mask}


def ours(volume, **kw):
    res = segment(volume, progress=False, **kw)
    t = res.table
    return {"centers": t.centers_um, "volumes": t["volume_um3"], "normals": t.normals, "radius": t["radius"],
            "thickness": t["thickness"], "solid": np.asarray(res.labels.data) > 0, "result": res}


# ------------------------------------------------------------------- scoring
def match(true_c, true_r, true_v, det_c, det_v):
    """One-to-one matches (nearest first): centroid within r/2 and volume within 30 %."""
    if len(det_c) == 0 or len(true_c) == 0:
        return np.zeros((0, 2), int)
    from scipy.spatial import cKDTree

    tree = cKDTree(det_c)
    pairs = []
    for i, (c, r, v) in enumerate(zip(true_c, true_r, true_v)):
        for j in tree.query_ball_point(c, 0.5 * r):
            if abs(det_v[j] - v) <= 0.3 * v:
                pairs.append((np.linalg.norm(det_c[j] - c), i, j))
    pairs.sort()
    used_t, used_d, out = set(), set(), []
    for _, i, j in pairs:
        if i not in used_t and j not in used_d:
            used_t.add(i)
            used_d.add(j)
            out.append((i, j))
    return np.array(out, int).reshape(-1, 2)


def score(table, frac, det):
    tc, tr, tv = table.centers_um, table["radius"], table.volumes_um3
    m = match(tc, tr, tv, det["centers"], det["volumes"])
    recall = len(m) / max(len(tc), 1)
    precision = len(m) / max(len(det["centers"]), 1)
    if len(m):
        cosang = np.abs(np.sum(table.normals[m[:, 0]] * det["normals"][m[:, 1]], axis=1))
        ang = np.degrees(np.arccos(np.clip(cosang, 0, 1)))
        med, p90 = float(np.median(ang)), float(np.percentile(ang, 90))
    else:
        med = p90 = float("nan")
    r_err = t_err = float("nan")
    if det["radius"] is not None and len(m):
        r_err = float(np.median(np.abs(det["radius"][m[:, 1]] / tr[m[:, 0]] - 1)))
        t_err = float(np.median(np.abs(det["thickness"][m[:, 1]] / table["thickness"][m[:, 0]] - 1)))
    true_phi = float(np.asarray(frac.data, np.float64).mean())
    seg_phi = float(det["solid"].mean())
    grey = det["result"].meta["volume_fraction_grey"] if "result" in det else None
    return {"n_true": len(tc), "n_det": len(det["centers"]), "recall": recall, "precision": precision,
            "normal_med_deg": med, "normal_p90_deg": p90, "radius_err": r_err, "thickness_err": t_err,
            "phi_true": true_phi, "phi_err": seg_phi / true_phi - 1,
            "phi_grey_err": (grey / true_phi - 1) if grey is not None else float("nan")}


def run_case(name, table, box, *, voxel_um, psf_um, halo, snr, seed, methods):
    frac, img = render(table, box, voxel_um=voxel_um, psf_um=psf_um, halo=halo, snr=snr, seed=seed)
    t_vox = THICKNESS_UM / voxel_um
    rows = []
    for method in methods:
        t0 = time.perf_counter()
        if method == "oriented":  # the defaults (Otsu)
            det = ours(img, separation="oriented")
        elif method == "oriented-mid":  # volume-preserving threshold, known platelet thickness
            det = ours(img, separation="oriented", threshold="midpoint", thickness_um=THICKNESS_UM)
        elif method == "watershed":
            det = ours(img, separation="watershed", threshold="midpoint", thickness_um=THICKNESS_UM)
        else:
            det = skimage_pipeline(img, min_distance_vox=max(1, int(round(t_vox / 2))))
        dt = time.perf_counter() - t0
        s = score(table, frac, det)
        s.update(scene=name, method=method, voxel_um=voxel_um, psf_um=psf_um, halo=halo, snr=snr, time_s=dt,
                 shape=img.shape)
        rows.append(s)
        print(fmt_row(s), flush=True)
    return rows


def fmt_row(s):
    return (f"{s['scene']:9s} {s['method']:12s} psf={s['psf_um']:.2f} halo={s['halo']:.1f} snr={s['snr']:>4} "
            f"n={s['n_true']:3d}/{s['n_det']:3d} R={s['recall']:.3f} P={s['precision']:.3f} "
            f"nerr med={s['normal_med_deg']:.2f} p90={s['normal_p90_deg']:.2f} "
            f"r={s['radius_err']:.3f} t={s['thickness_err']:.3f} dphi={100 * s['phi_err']:+.2f}% "
            f"grey={100 * s['phi_grey_err']:+.2f}% "
            f"t={s['time_s']:.2f}s")


def f1_error(s):
    """1 − F1 of detection (0 = every platelet found once, nothing else)."""
    p, r = s["precision"], s["recall"]
    return 1.0 - (2 * p * r / (p + r) if p + r > 0 else 0.0)


def denoise_sweep(table, box, *, snrs, strengths, voxel_um, psf_um=0.1, seed=7):
    """Denoise strength × noise level on one scene: time against detection error (1 − F1)."""
    rows = []
    for snr in snrs:
        frac, img = render(table, box, voxel_um=voxel_um, psf_um=psf_um, halo=0.0, snr=snr, seed=seed)
        for strength in strengths:
            kw = {"denoise": "auto"} if strength == "auto" else (
                {"denoise": "none"} if strength == 0 else {"denoise": "gaussian", "denoise_strength": strength})
            t0 = time.perf_counter()
            det = ours(img, **kw)
            dt = time.perf_counter() - t0
            sc = score(table, frac, det)
            used = det["result"].meta["denoise_strength"] if strength == "auto" else strength
            label = "none" if strength == 0 else f"gaussian σ={strength}" + (
                f" ({used:.2f})" if strength == "auto" else "")
            rows.append({"stage": "segment", "case": f"SNR {snr:g}", "setting": label, "time_s": dt, "error": f1_error(sc),
                         "error_metric": "1 − F1 of detection (wall scene)", "recall": sc["recall"],
                         "precision": sc["precision"], "normal_med_deg": sc["normal_med_deg"],
                         "phi_err": sc["phi_err"], "phi_grey_err": sc["phi_grey_err"]})
            print(f"denoise SNR={snr:g} σ={strength}: R={sc['recall']:.3f} P={sc['precision']:.3f} "
                  f"1-F1={rows[-1]['error']:.3f} nerr={sc['normal_med_deg']:.2f}° t={dt:.2f}s", flush=True)
        auto = [r for r in rows if r["case"] == f"SNR {snr:g}" and r["setting"].startswith("gaussian σ=auto")]
        for r in rows:
            if r["case"] == f"SNR {snr:g}" and auto:
                r["baseline_time_s"] = auto[0]["time_s"]
                r["ratio"] = auto[0]["time_s"] / r["time_s"]
    return rows


def chunk_sweep(n_vox, chunk_sizes):
    """Chunked (out-of-core) against whole-volume segmentation: time, and labels that differ."""
    img = speed_stack(n_vox)
    t0 = time.perf_counter()
    whole = segment(img, progress=False)
    base = time.perf_counter() - t0
    ref = np.asarray(whole.labels.data)
    rows = [{"stage": "segment", "case": f"chunks ({n_vox}³)", "setting": "whole volume", "time_s": base,
             "error": 0.0, "error_metric": "fraction of voxels whose label differs from the whole-volume run",
             "baseline_time_s": base, "ratio": 1.0, "n_particles": len(whole.table)}]
    print(f"chunks {n_vox}³ whole: {base:.2f} s, {len(whole.table)} particles", flush=True)
    for c in chunk_sizes:
        t0 = time.perf_counter()
        res = segment(img, chunks=c, progress=False)
        dt = time.perf_counter() - t0
        diff = float(np.mean(np.asarray(res.labels.data) != ref))
        rows.append({"stage": "segment", "case": f"chunks ({n_vox}³)", "setting": f"chunks {c}³", "time_s": dt,
                     "error": diff, "error_metric": rows[0]["error_metric"], "baseline_time_s": base,
                     "ratio": base / dt, "n_particles": len(res.table)})
        print(f"chunks {c}³: {dt:.2f} s ({base / dt:.2f}× whole), labels differing {diff:.2e}", flush=True)
    return rows


def goals_section(acc, speed):
    """The issue's goals at 10 voxels per thickness, SNR 5 (PSF 0.1 µm, no halo), from this run's rows."""
    at = {(r["scene"], r["method"]): r for r in acc if (r["psf_um"], r["halo"], r["snr"]) == (0.1, 0.0, 5.0)}
    if not all((sc, "oriented") in at for sc in ("isolated", "wall", "random")):
        return []
    iso, wall = at["isolated", "oriented"], at["wall", "oriented"]
    grey = max(abs(at[sc, "oriented"]["phi_grey_err"]) for sc in ("isolated", "wall", "random"))
    vox = [100 * at[sc, "oriented"]["phi_err"] for sc in ("isolated", "wall", "random")]
    rows = [("isolated: recall, precision ≥ 0.95", f"{iso['recall']:.2f} / {iso['precision']:.2f}",
             iso["recall"] >= 0.95 and iso["precision"] >= 0.95),
            ("isolated: median normal error ≤ 2°", f"{iso['normal_med_deg']:.2f}°", iso["normal_med_deg"] <= 2),
            ("dense aligned wall: recall ≥ 0.85", f"{wall['recall']:.2f}", wall["recall"] >= 0.85),
            ("dense wall: median normal error ≤ 3°", f"{wall['normal_med_deg']:.2f}°", wall["normal_med_deg"] <= 3),
            ("volume fraction within 2 % (relative), every scene",
             f"grey-value estimate: largest error {100 * grey:.2f} % (voxel count with Otsu: "
             f"{', '.join(f'{v:+.1f} %' for v in vox)})", grey <= 0.02)]
    if len(speed) == 2:
        ours_t, sk_t = speed[0]["time_s"], speed[1]["time_s"]
        rows += [(f"{speed[0]['shape']} 16-bit end to end < 20 s", f"{ours_t:.1f} s", ours_t < 20),
                 ("not slower than the scikit-image pipeline", f"{sk_t / ours_t:.1f}× faster", sk_t >= ours_t)]
    out = ["", "## Goals (issue 4: 10 voxels per thickness, SNR 5, PSF 0.1 µm, defaults)", "",
           "| goal | this run | met? |", "|---|---|---|"]
    return out + [f"| {g} | {v} | {'yes' if ok else '**no**'} |" for g, v, ok in rows]


def write_page(path, *, command, acc, den, chunks, speed, voxel):
    """The results page (benchmarks/results_segment.md) from this run's rows."""
    from _common import machine

    m = machine()
    out = ["# `tomocompare segment` — accuracy and speed against ground truth", "",
           f"Command: `{command}`. Machine: {m['cores']} cores, {m['cpu']}, Python {m['python']}, commit "
           f"{m['commit']}; written {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. The machine is shared:"
           " absolute times are inflated by other jobs; ratios are measured in the same run.", "",
           f"Ground truth: particle tables → `voxelize(mode=\"fraction\")` → `synthetic_tomogram` (16-bit, "
           f"background 0.2, foreground 0.8, Gaussian PSF σ, phase halo, Gaussian noise, SNR = 0.6/σ_noise); voxel "
           f"{voxel} µm = platelet thickness/{THICKNESS_UM / voxel:.0f}. Scenes: **isolated** (8 platelets, "
           "R ~ N(4, 1) µm, isotropic, ≥ 1 µm apart), **wall** (platelets stacked face to face along x in "
           "columns, gaps uniform in 0–0.1 µm = 0–1 voxel, normals x ± 0.5°), **random** (random sequential "
           "packing, 8 % solid, touching allowed). Pipelines: `oriented` = `segment()` defaults (Otsu); "
           "`oriented-mid` = `threshold=\"midpoint\", thickness_um=1`; `watershed` = our pipeline with the plain "
           "distance-map watershed; `skimage` = Gaussian σ 1 → `threshold_otsu` → `remove_small_objects(64)` → "
           "EDT → `peak_local_max(min_distance = t/2)` → `watershed` → `regionprops`.", "",
           "Matching: centroid within R/2 and volume within 30 % (one-to-one, nearest first). dφ voxels = "
           "segmented solid voxels / true mean fraction − 1; dφ grey = the grey-value (partial-volume) estimate "
           "`meta[\"volume_fraction_grey\"]` / true − 1 (`tomocompare/_partial_volume.py`).", "",
           "## 1. Accuracy", "",
           "| scene | pipeline | PSF µm | halo | SNR | true/found | R | P | normal med / p90 ° | radius err | "
           "thickness err | dφ voxels | dφ grey | time s |", "|" + "---|" * 14]
    for r in acc:
        g = "—" if not np.isfinite(r["phi_grey_err"]) else f"{100 * r['phi_grey_err']:+.2f}%"
        out.append(f"| {r['scene']} | {r['method']} | {r['psf_um']:.2f} | {r['halo']:.1f} | {r['snr']} | "
                   f"{r['n_true']}/{r['n_det']} | {r['recall']:.3f} | {r['precision']:.3f} | "
                   f"{r['normal_med_deg']:.2f} / {r['normal_p90_deg']:.2f} | {r['radius_err']:.3f} | "
                   f"{r['thickness_err']:.3f} | {100 * r['phi_err']:+.2f}% | {g} | {r['time_s']:.2f} |")
    if den:
        out += ["", "## 2. Denoise strength × noise level (wall scene, PSF 0.1 µm; baseline = `auto` at the same SNR)",
                "", "| SNR | denoising | R | P | 1 − F1 | normal med ° | dφ grey | time s | ratio auto/this |",
                "|---|---|---|---|---|---|---|---|---|"]
        out += [f"| {r['case'][4:]} | {r['setting']} | {r['recall']:.3f} | {r['precision']:.3f} | {r['error']:.3f} | "
                f"{r['normal_med_deg']:.2f} | {100 * r['phi_grey_err']:+.2f}% | {r['time_s']:.2f} | "
                f"{r.get('ratio', float('nan')):.2f} |" for r in den]
    if chunks:
        out += ["", f"## 3. Chunk size (out-of-core blocks; {chunks[0]['case']}, speed stack below)", "",
                "| setting | time s | ratio whole/this | voxels with another label | particles |",
                "|---|---|---|---|---|"]
        out += [f"| {r['setting']} | {r['time_s']:.2f} | {r['ratio']:.2f} | {r['error']:.1e} | {r['n_particles']} |"
                for r in chunks]
    if speed:
        out += ["", "## 4. Speed: n³ uint16 stack (voxel t/5, random packing 10 %, SNR 5, PSF 0.2 µm)", "",
                "| pipeline | shape | time s | breakdown |", "|---|---|---|---|"]
        out += [f"| {r['method']} | {r['shape']} | {r['time_s']:.2f} | {r.get('breakdown', '')} |" for r in speed]
        if len(speed) == 2:
            out.append(f"\nRatio scikit-image / ours = **{speed[1]['time_s'] / speed[0]['time_s']:.2f}×** (same run).")
    out += goals_section(acc, speed)
    tmp = str(path) + ".tmp"
    with open(tmp, "w") as fh:
        fh.write("\n".join(out) + "\n")
    os.replace(tmp, path)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="smaller volumes and fewer settings (a few minutes)")
    p.add_argument("--no-speed", action="store_true", help="skip the 512³ speed run")
    p.add_argument("--speed-only", action="store_true", help="only the speed run")
    p.add_argument("--methods", default="oriented,skimage", help="speed run: which pipelines (comma-separated)")
    p.add_argument("--json", metavar="PATH", help="write the result rows (time, error) as JSON")
    p.add_argument("--page", metavar="MD", default=os.path.join(os.path.dirname(__file__), "results_segment.md"),
                   help="results page to write (default benchmarks/results_segment.md)")
    args = p.parse_args(argv)
    from _common import write_rows

    voxel = THICKNESS_UM / 10
    edge = 20.0
    if args.speed_only:  # rerun the speed section; with --json, the page keeps that file's other rows
        speed = speed_run(256 if args.quick else 512, methods=tuple(args.methods.split(",")))
        if not (args.json and os.path.exists(args.json)):
            return speed
        import json

        rows = [r for r in json.load(open(args.json))["rows"] if not r.get("case", "").startswith("speed")]
        acc = [r for r in rows if "scene" in r]
        den = [r for r in rows if r.get("case", "").startswith("SNR")]
        chunks = [r for r in rows if r.get("case", "").startswith("chunks")]
        write_rows(rows + [dict(stage="segment", case="speed", setting=r["method"], **r) for r in speed], args.json)
        write_page(args.page, command="python benchmarks/bench_segment.py (speed section: --speed-only)",
                   acc=acc, den=den, chunks=chunks, speed=speed, voxel=voxel)
        return speed
    methods = ("oriented", "oriented-mid", "watershed", "skimage")
    settings = [(0.1, 0.0, 5.0)] if args.quick else [(0.1, 0.0, 5.0), (0.1, 0.0, 2.5), (0.2, 0.0, 5.0),
                                                      (0.1, 0.5, 5.0), (0.1, 0.0, float("inf"))]
    scenes = {"isolated": isolated_scene(edge, n=8, seed=1),
              "wall": wall_scene(edge if args.quick else 24.0, seed=2),
              "random": random_scene(edge, volume_fraction=0.08, seed=3)}
    print(f"# {platform.node()} {platform.processor() or platform.machine()} cores={os.cpu_count()} "
          f"python {sys.version.split()[0]}; voxel {voxel} µm = thickness/10")
    acc = []
    for psf, halo, snr in settings:
        for name, (table, box) in scenes.items():
            acc += run_case(name, table, box, voxel_um=voxel, psf_um=psf, halo=halo, snr=snr, seed=7,
                            methods=methods)
    wall_table, wall_box = wall_scene(edge, seed=2)
    den = denoise_sweep(wall_table, wall_box, voxel_um=voxel, snrs=(5.0,) if args.quick else (2.5, 5.0, 10.0),
                        strengths=("auto", 0, 0.7, 1.5) if args.quick else ("auto", 0, 0.5, 0.7, 1.0, 1.5, 2.0))
    n_speed = 256 if args.quick else 512
    chunks = chunk_sweep(256, (64, 128) if args.quick else (64, 96, 128))
    speed = [] if args.no_speed else speed_run(n_speed)
    rows = [dict(stage="segment", case=f"{r['scene']} {r['method']}", setting=f"psf {r['psf_um']} halo "
                 f"{r['halo']} snr {r['snr']}", error=f1_error(r), error_metric="1 − F1 of detection", **{
                     k: v for k, v in r.items() if k not in ("shape",)}) for r in acc] + den + chunks
    write_rows(rows + [dict(stage="segment", case="speed", setting=r["method"], **r) for r in speed], args.json)
    command = "python benchmarks/bench_segment.py" + (" --quick" if args.quick else "") + (
        " --no-speed" if args.no_speed else "") + (f" --json {os.path.relpath(args.json)}" if args.json else "")
    write_page(args.page, command=command, acc=acc, den=den, chunks=chunks, speed=speed, voxel=voxel)
    return rows


def speed_stack(n_vox):
    """The n³ uint16 speed-test stack (voxel = thickness/5, random packing at 10 %), cached in $TMPDIR."""
    import tempfile

    from analysis import Volume

    cache = os.path.join(os.environ.get("TOMOCOMPARE_BENCH_CACHE", tempfile.gettempdir()),
                         f"tomocompare-bench-segment-{n_vox}.npy")
    voxel = THICKNESS_UM / 5
    if os.path.exists(cache):
        return Volume(np.load(cache, mmap_mode=None), voxel)
    edge = n_vox * voxel
    table, box = random_scene(edge, volume_fraction=0.10, seed=5)
    _, img = render(table, box, voxel_um=voxel, psf_um=0.2, halo=0.0, snr=5.0, seed=9)
    np.save(cache, np.asarray(img.data))
    return img


def speed_run(n_vox, methods=("oriented", "skimage")):
    """End-to-end time on an n³ 16-bit stack, ours vs. scikit-image, same run."""
    img = speed_stack(n_vox)
    rows = []
    for method in methods:
        t0 = time.perf_counter()
        if method == "oriented":
            det = ours(img)
            extra = ", ".join(f"{k[:-2]} {v:.1f} s" for k, v in det["result"].meta["timings_s"].items()
                              if k != "total_s")
        else:
            det = skimage_pipeline(img, min_distance_vox=3)
            extra = ""
        dt = time.perf_counter() - t0
        print(f"speed {img.shape} uint16 {method:9s} {dt:.2f} s  n_det={len(det['centers'])} {extra}", flush=True)
        rows.append({"method": method, "shape": "×".join(map(str, img.shape)), "time_s": dt,
                     "breakdown": f"{len(det['centers'])} particles; {extra}" if extra else
                     f"{len(det['centers'])} regions"})
    if len(rows) == 2:
        print(f"speed ratio skimage/ours = {rows[1]['time_s'] / rows[0]['time_s']:.2f}")
    return rows


if __name__ == "__main__":
    main()
