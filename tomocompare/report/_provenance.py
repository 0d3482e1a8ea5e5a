"""Where a report came from: inputs, parameters and versions — complete in report.json, in words
in the HTML (no Python reprs, no placeholders)."""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import platform
import sys

from ._sides import Side

__all__ = ["provenance", "provenance_rows"]

_DISTRIBUTIONS = ("numpy", "scipy", "scikit-image", "matplotlib", "pyvista", "vtk", "dask", "h5py", "tifffile",
                  "jinja2")


def _version(dist):
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def _versions(model: Side, experiment: Side) -> dict:
    from .. import __version__

    out = {"tomocompare": __version__, "python": sys.version.split()[0], "platform": platform.platform()}
    for dist in _DISTRIBUTIONS:
        out[dist] = _version(dist)
    out["lammps_package"] = _version("lammps")
    for side in (model, experiment):
        if side.run_meta:
            for key in ("lammps_version", "lammps"):
                if key in side.run_meta:
                    out[f"lammps_run_{side.name}"] = side.run_meta[key]
                    break
    return out


def _describe_input(side: Side) -> dict:
    d = {"source": side.source, "kind": side.kind, "label": side.label,
         "n_particles": None if side.table is None else len(side.table)}
    if side.volume is not None:
        d.update(shape_zyx=list(side.volume.shape), voxel_size_um_zyx=list(side.volume.voxel_size_um),
                 volume_kind=side.volume.kind)
        if side.volume.meta.get("imaging"):
            d["imaging"] = side.volume.meta["imaging"]
    if side.run_meta:
        d["run"] = {k: side.run_meta[k] for k in side.run_meta if not isinstance(side.run_meta[k], (list, dict))
                    or k in ("box_um", "scene")}
    return d


def provenance(model: Side, experiment: Side, parameters: dict) -> dict:
    """The provenance block of report.json: creation time, command, inputs, parameters, versions."""
    return {
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "command": " ".join(sys.argv) if sys.argv and "tomocompare" in sys.argv[0] else None,
        "inputs": {"model": _describe_input(model), "experiment": _describe_input(experiment)},
        "parameters": {**parameters, "model": model.options, "experiment": experiment.options},
        "versions": _versions(model, experiment),
    }


# --------------------------------------------------------------------------- in words
def _g(v, unit=""):
    """A number in words: 4 significant digits, no trailing zeros, a unit after a thin space."""
    if isinstance(v, float):
        text = f"{v:.0f}" if abs(v) >= 1e4 else f"{v:.4g}"
    else:
        text = str(v)
    return text.replace("-", "−") + (f" {unit}" if unit else "")


def _words(d: dict, spec) -> str:
    """``key label`` pairs of ``d`` that are set, as 'label value' joined by ' · '."""
    out = []
    for key, label, unit in spec:
        v = d.get(key)
        if v is None or v == "" or v == {} or v == []:
            continue
        out.append(f"{label} {_g(v, unit)}" if label else _g(v, unit))
    return " · ".join(out)


def _input_words(d: dict) -> str:
    kind = {"run": "simulation run", "table": "particle table", "stack": "image stack"}.get(d["kind"], d["kind"])
    text = f"{kind}: {d['source']}"
    if d.get("shape_zyx"):
        z, y, x = d["shape_zyx"]
        vs = d.get("voxel_size_um_zyx") or []
        size = _g(vs[0], "µm") if vs and len(set(vs)) == 1 else " × ".join(_g(v) for v in vs) + " µm"
        text += f"; {x} × {y} × {z} voxels (x, y, z) of {size}, {d.get('volume_kind')}"
    if d.get("n_particles") is not None:
        text += f"; {d['n_particles']} particles" + (" segmented" if d["kind"] == "stack" else "")
    return text


def _run_words(run: dict) -> str:
    scene = run.get("scene") or {}
    fronts, parts = scene.get("fronts") or {}, scene.get("particles") or {}
    words = [f"scene {scene['name']}" if scene.get("name") else None,
             f"seed {run['seed']}" if run.get("seed") is not None else None,
             f"{run['n_bodies']} bodies" if run.get("n_bodies") is not None else None,
             f"{parts['shape']}s" if parts.get("shape") else None,
             f"fronts at {_g(fronts['speed_um_s'], 'µm/s')}" if fronts.get("speed_um_s") is not None else None,
             f"engulfment rule {run['engulfment']}" if run.get("engulfment") else None,
             f"λ {_g(run['wavelength_um'], 'µm')}" if run.get("wavelength_um") is not None else None,
             f"{run['steps']} steps over {_g(run['time_s'], 's')}" if run.get("steps") and run.get("time_s") else None,
             f"jam frame {run['jam_frame']}" if run.get("jam_frame") is not None else "did not jam",
             f"stopped: {str(run['stop_reason']).replace('_', ' ')}" if run.get("stop_reason") else None]
    return " · ".join(w for w in words if w)


def _lammps_words(v) -> str:
    if isinstance(v, dict):
        main = v.get("lammps") or v.get("version")
        extra = [f"{k.replace('_package', '').replace('_', ' ')} {val}" for k, val in v.items()
                 if k not in ("lammps", "version") and val is not None]
        return f"LAMMPS {main}" + (f" ({', '.join(extra)})" if extra else "")
    return f"LAMMPS {v}"


_MEASURE = (("axis", "wall normal asked", ""), ("bins", "bins", ""), ("orientation_bins", "orientation bins", ""),
            ("section_voxel_um", "section pixel", "µm"))
_SIDE = (("axis", "wall normal asked", ""), ("wavelength", "λ", "µm"), ("connectivity", "connectivity", ""),
         ("contact_tolerance_um", "contact tolerance", "µm"), ("threshold", "density threshold", ""),
         ("voxel_size", "voxel size given", "µm"), ("fov", "field of view", ""), ("flatten", "flatten", ""),
         ("density", "stack density from", ""), ("grey_levels", "grey levels", ""))
_SEGMENT = (("threshold_method", "threshold", ""), ("threshold", "at grey value", ""), ("denoise", "denoise", ""),
            ("denoise_strength", "strength", ""), ("separation", "separation", ""),
            ("min_size_voxels", "smallest segment", "voxels"), ("snr", "SNR", ""),
            ("volume_fraction_binary", "solid fraction (voxels)", ""),
            ("volume_fraction_grey", "solid fraction (grey values)", ""))


def provenance_rows(prov: dict, labels: dict) -> list:
    """The provenance of report.json as [item, text] rows for the HTML."""
    rows = [["created (UTC)", prov["created_utc"]]]
    if prov.get("command"):
        rows.append(["command", prov["command"]])
    par = prov["parameters"]
    rows.append(["measured with", _words(par, _MEASURE)])
    for side in ("model", "experiment"):
        d, opts = prov["inputs"][side], par.get(side) or {}
        rows.append([f"{labels[side]}: input", _input_words(d)])
        side_words = _words({**opts, "wavelength": opts.get("wavelength") or "recorded, else estimated"}, _SIDE)
        rows.append([f"{labels[side]}: options", side_words])
        if opts.get("segmentation"):
            rows.append([f"{labels[side]}: segmentation", _words(opts["segmentation"], _SEGMENT)])
        if d.get("run"):
            rows.append([f"{labels[side]}: simulation", _run_words(d["run"])])
    ver = dict(prov["versions"])
    for side in ("model", "experiment"):
        if f"lammps_run_{side}" in ver:
            rows.append([f"{labels[side]}: LAMMPS of the run", _lammps_words(ver.pop(f"lammps_run_{side}"))])
    plat = ver.pop("platform", None)
    rows.append(["software", " · ".join(f"{k.replace('_package', '')} {v}" for k, v in ver.items() if v)])
    if plat:
        rows.append(["platform", plat])
    return rows
