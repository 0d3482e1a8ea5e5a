"""The two sides of a report: one input each (run directory, particle table or stack), loaded and measured.

A side's ξ origin is decided once, when it is measured (:attr:`Side.xi_origin_um`): every profile,
the orientation bins and the cross-section of that side use it.

Each side is measured along its own wall normal (:attr:`Side.wall_normal`): the axis asked for
(``x``, ``y``, ``z``, a vector, or ``auto``: a run's recorded ``wall_axis``, else detected from the
data). When a side's normal is not a named axis or it holds several complete walls, the report
lines the walls up (:attr:`Side.per_wall`, set for both sides at once by
:func:`~tomocompare.report.build_report`): a side's profile is then the mean ± sd across its
complete walls of their reduced profiles, ξ about each wall's own centre, scaled by λ
(:mod:`tomocompare._profile_walls`), and its orientation bins fold every platelet onto the nearest
complete wall.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from analysis import InputError, ParticleTable, Volume, read_particles

from .._run_dir import run_wall_table
from ..io import read_run_json

__all__ = ["Side", "load_side", "DENSITY_KEYS", "axis_text"]

#: Summary keys that describe the density profile (taken from the voxels of a stack).
DENSITY_KEYS = ("volume_fraction", "max_density", "mean_density", "wall_thickness_um", "wall_lo_um", "wall_hi_um",
                "wall_centre_um", "wavelength_um", "structure", "inner_border_ratio", "threshold_value",
                "wall_normal", "wall_normal_uncertainty_deg", "n_walls", "n_walls_complete", "wavelength_sd_um",
                "walls", "field_of_view", "sample_fraction")



@dataclass
class Side:
    """One side of a report, loaded and measured.

    Attributes
    ----------
    name : {"model", "experiment"}
    label : str
        Shown in legends.
    kind : {"run", "table", "stack"}
    source : str
        Path or description of the input.
    table : ParticleTable or None
        The particles measured (final frame of a run, the table, or the segmented stack).
    volume : Volume or None
        The stack as read (stacks only).
    labels : Volume or None
        Segmentation labels (stacks only).
    result : ProfileResult
        From :func:`tomocompare.profile.measure` on ``table`` (or the run directory): orientation,
        networks and, for runs and tables, the density.
    voxel_result : ProfileResult or None
        Stacks: :func:`tomocompare.profile.measure` of the stack itself (voxel counts above the
        threshold, connected regions), on the same λ. It is the stack's density source.
    trajectory : TimeLapse or None
        :func:`tomocompare.profile.measure_trajectory` of a run.
    fronts_um : (lo, hi) or None
        Ice-front positions along the axis at the measured frame (runs), µm.
    xi_origin_um : float or None
        The one ξ origin of this side, µm along the axis: the midpoint of the half-maximum wall
        limits of its density profile (else the profile's own wall centre). Decided when the side is
        made; ``ξ = (position − xi_origin_um) / λ`` in every profile, bin and section of the side.
        With :attr:`per_wall`, each wall's own centre instead (the reference wall's is this one).
    per_wall : bool
        Profiles are the walls' mean reduced profile (module notes); set by the report for both
        sides at once, and only where the side has a complete wall.
    run_meta : dict or None
        ``run.json`` of a run.
    options : dict
        Parameters used to load and measure this side.
    """

    name: str
    label: str
    kind: str
    source: str
    table: ParticleTable | None
    result: object
    volume: Volume | None = None
    labels: Volume | None = None
    voxel_result: object = None
    trajectory: object = None  # a tomocompare.profile.TimeLapse
    run_meta: dict | None = None
    options: dict = field(default_factory=dict)
    fronts_um: tuple | None = None
    xi_origin_um: float | None = None
    per_wall: bool = False

    def __post_init__(self):
        if self.xi_origin_um is None:
            self.xi_origin_um = _xi_origin(self.density_result.summary)

    @property
    def density_result(self):
        """Where the density comes from: the stack's voxels for stacks, else the particles."""
        return self.voxel_result if self.voxel_result is not None else self.result

    @property
    def summary(self) -> dict:
        """The particle summary, with the density keys taken from :attr:`density_result`."""
        out = dict(self.result.summary)
        if self.voxel_result is not None:
            vs = self.voxel_result.summary
            out.update({k: vs.get(k) for k in DENSITY_KEYS})
            out["density_source"] = "stack voxels"
            out["particle_density"] = {k: self.result.summary.get(k) for k in DENSITY_KEYS}
        else:
            out["density_source"] = "particles"
        if self.per_wall:  # like with like: the peak of the walls' mean reduced profile on both sides
            mean = np.asarray(self.walls.get("mean", []), float)
            if np.isfinite(mean).any():
                out["max_density"] = float(np.nanmax(mean))
        return out

    @property
    def walls(self) -> dict:
        """The walls along the normal of :attr:`density_result` (``ProfileResult.walls``)."""
        return getattr(self.density_result, "walls", None) or {}

    @property
    def n_complete_walls(self) -> int:
        return len(self.walls.get("complete") or [])

    @property
    def wall_normal(self) -> np.ndarray:
        """Unit wall normal of this side (x, y, z), as measured or given."""
        n = self.density_result.summary.get("wall_normal")
        if n is None:
            return np.eye(3)["xyz".index(self.named_axis)]
        return np.asarray(n, float)

    @property
    def named_axis(self) -> str:
        """The measured axis when it is x, y or z; else the axis nearest the wall normal (sections, renders)."""
        a = self.density_result.summary.get("axis")
        if isinstance(a, str) and a in ("x", "y", "z"):
            return a
        n = self.density_result.summary.get("wall_normal")
        return "xyz"[int(np.argmax(np.abs(n)))] if n is not None else "x"

    @property
    def tilted(self) -> bool:
        """The wall normal is not a named axis (given as a vector or detected)."""
        a = self.density_result.summary.get("axis")
        return not (isinstance(a, str) and a in ("x", "y", "z"))

    @property
    def complete_wall_centres_um(self) -> np.ndarray:
        """Centres (µm along the normal) of the complete walls, in increasing position."""
        table = self.walls.get("table") or []
        return np.array([table[i]["centre_um"] for i in self.walls.get("complete") or []], float)

    @property
    def comparison_centre_um(self) -> float | None:
        """The ξ origin both sides are compared about (:attr:`xi_origin_um`), µm.

        A run's own profile is centred on its fronts, a stack's on its wall (it has no fronts);
        comparing a run with a stack on those two definitions shifts one profile against the other
        (by 0.27 µm in the demo). The report therefore re-centres both sides on the same
        definition, the half-maximum wall limits of their density profiles, once per side.
        """
        return self.xi_origin_um

    @property
    def wall_centre_um(self) -> float | None:
        """The ξ origin (:attr:`xi_origin_um`): the orientation bins and the cross-sections use it too."""
        return self.xi_origin_um

    def _recentred(self, prof: dict) -> dict:
        prof = {k: np.asarray(v) for k, v in prof.items()}
        c, lam = self.xi_origin_um, self.wavelength_um
        if c is not None and lam and "position_um" in prof:
            prof["reduced_position"] = (np.asarray(prof["position_um"], float) - c) / lam
        return prof

    @staticmethod
    def _reduced(walls: dict) -> dict:
        xi = np.asarray(walls["xi_edges"], float)
        dens = np.asarray(walls["density"], float).reshape(-1, xi.size - 1)
        return {"reduced_position": 0.5 * (xi[:-1] + xi[1:]), "density": np.asarray(walls["mean"], float),
                "density_sd": np.asarray(walls["sd"], float), "n_walls": np.isfinite(dens).sum(axis=0)}

    @property
    def profile(self) -> dict:
        """The density profile of :attr:`density_result`: with :attr:`per_wall` the walls' mean reduced
        profile (``reduced_position``, ``density`` = mean, ``density_sd``, ``n_walls`` per bin), else the
        profile CSV columns of docs/contracts.md with ξ about :attr:`xi_origin_um`."""
        if self.per_wall:
            return self._reduced(self.walls)
        return self.profile_along_normal

    @property
    def profile_along_normal(self) -> dict:
        """The profile CSV columns of docs/contracts.md along the whole normal, ξ about :attr:`xi_origin_um`."""
        return self._recentred(self.density_result.profile)

    @property
    def particle_profile(self) -> dict:
        """The profile of the particles (for stacks: of the segmented particles), as :attr:`profile`."""
        walls = getattr(self.result, "walls", None) or {}
        if self.per_wall and walls.get("complete"):
            return self._reduced(walls)
        return self._recentred(self.result.profile)

    @property
    def wavelength_um(self) -> float | None:
        w = self.summary.get("wavelength_um")
        return None if w is None else float(w)


def _xi_origin(summary: dict) -> float | None:
    """Midpoint of the wall limits of a density summary, else its wall centre, else None (µm)."""
    lo, hi = summary.get("wall_lo_um"), summary.get("wall_hi_um")
    if lo is not None and hi is not None:
        return 0.5 * (float(lo) + float(hi))
    c = summary.get("wall_centre_um")
    return None if c is None else float(c)


# --------------------------------------------------------------------------- loading
def segmentation_notes(*sides) -> list:
    """The report's notes from the segmentation of its stack sides: one per warning of
    :func:`tomocompare.segment.segment` (regions flagged merged, the table's density against the voxels')."""
    return [f"{side.label}: segmentation: {w}" for side in sides
            for w in (side.options or {}).get("segmentation_warnings") or []]


def axis_text(axis):
    """An ``axis`` argument as text (a vector as ``NX,NY,NZ``), for the provenance; None stays None."""
    if axis is None or isinstance(axis, str):
        return axis
    return ",".join(f"{float(v):.6g}" for v in np.asarray(axis, float).reshape(-1))


def _mask_text(mask):
    """A ``mask`` argument as text for the provenance: its path, or the shape of an in-memory mask; None stays None."""
    if mask is None or isinstance(mask, (str, Path)):
        return None if mask is None else str(mask)
    return f"<mask {tuple(np.shape(getattr(mask, 'data', mask)))}>"


def _profile_module():
    from .. import profile  # imported when first needed: the report module loads fast

    return profile


def _segment_module():
    # the module, not the function tomocompare.segment that the package exports under the same name
    return importlib.import_module("tomocompare.segment")


def _classify_path(path: Path) -> str:
    """``run``, ``table``, ``trajectory`` or ``stack`` for an input path: the profile's resolver
    (:func:`tomocompare.profile.input_kind`, one place that tells inputs apart), a volume called a stack."""
    kind = _profile_module().input_kind(path)
    return "stack" if kind == "volume" else kind


def _per_particle(result, table, *names):
    """First attribute of ``result`` among ``names`` as one value per row of ``table``, else None.

    Orientation arrays of :func:`tomocompare.profile.measure` hold the platelets only; they are
    spread onto the table rows (NaN for cubes and spheres).
    """
    if table is None:
        return None
    n = len(table)
    plate = np.asarray(table["shape"]) == "platelet"
    for name in names:
        v = getattr(result, name, None)
        if v is None or isinstance(v, Volume):
            continue
        v = np.asarray(v, dtype=float).reshape(-1)
        if v.size == n:
            return v
        if v.size == int(plate.sum()) and v.size:
            out = np.full(n, np.nan)
            out[plate] = v
            return out
    return None


def _angles(result, name):
    """Per-platelet (or per-sample) angles of a result, deg, as a float array (may be empty)."""
    v = getattr(result, name, None)
    return np.zeros(0) if v is None or isinstance(v, Volume) else np.asarray(v, dtype=float).reshape(-1)


def load_side(source, *, name: str = "model", label: str | None = None, axis: str = "x", bins: int = 40,
              wavelength=None, voxel_size=None, threshold=None, connectivity: int = 26,
              contact_tolerance_um=None, segment_options: dict | None = None,
              trajectory: bool = True, max_frames: int = 24, mask=None, fov=None, roi_um=None, flatten=None,
              density: str = "voxels", grey_levels=None) -> Side:
    """Load one input and measure it.

    Parameters
    ----------
    source : str, Path, ParticleTable or Volume
        A run directory (``run.json`` inside), a particle table (``.csv``, ``.npz``,
        ``file.h5[:/group]``), a stack (``.tif``, folder of slices, ``file.h5:/dataset``, ``.zarr``)
        or an in-memory table / volume.
    name : {"model", "experiment"}
        Which side (sets colours and file names).
    axis : {"x", "y", "z", "auto"}, "NX,NY,NZ" or (3,) floats
        Wall normal (:func:`tomocompare.profile.measure`); ``auto`` for a run is its recorded
        ``wall_axis`` (the run knows it), else detected like any other input.
    bins : int
        Profile bins over the box along the axis (with several walls: over one period of each).
    wavelength : float, "auto" or None
        Structural wavelength λ in µm; ``None``: the one recorded in a run / table / stack meta,
        else estimated from the period of the density profile; ``"auto"``: always estimated.
    voxel_size : float or (z, y, x), optional
        For stacks without calibration, µm.
    threshold : str, float or None
        Solid threshold of a grayscale stack's voxels, as :func:`tomocompare.profile.measure` (None: its
        default for the route).
    connectivity : {6, 18, 26}
        For connected regions of a volume.
    contact_tolerance_um : float, optional
        Gap below which two particles touch (networks); ``None`` keeps the profile default.
    segment_options : dict, optional
        Keyword arguments of :func:`tomocompare.segment.segment` for stacks.
    trajectory : bool
        Measure the trajectory of a run (for the dynamics figures).
    max_frames : int
        At most this many frames of the trajectory are measured, evenly spaced, first and last included.
    mask : path, Volume or ndarray, optional
        Stacks: the sample (non-zero voxels), same shape as the stack.
    fov : {"auto", "none"}, optional
        Stacks: ``auto`` keeps the cylindrical field of view about z.
    roi_um : (x0, x1, y0, y1, z0, z1), optional
        Stacks: the sample's box, µm.
    flatten : {"radial", "none"}, optional
        Grayscale stacks: ring artefacts and cupping removed (:func:`tomocompare._sample_mask.radial_flatten`)
        before the density threshold and the segmentation; None: by default when ``fov="auto"`` finds a
        cylindrical field of view (:func:`tomocompare._sample_mask.default_flatten`).

        ``mask``, ``fov``, ``roi_um`` and ``flatten`` are applied to a stack exactly as
        :func:`tomocompare.profile.measure` applies them (:func:`tomocompare._sample_mask.prepare_stack`):
        the stack's densities are fractions of the sample; the segmentation sees the flattened stack and
        keeps the particles whose centre lies in the sample. Other inputs ignore them.
    density : {"voxels", "grey"}
        Grayscale stacks: the density from the voxels above ``threshold`` or from the grey values
        (partial volume; ``grey_levels`` = (background, solid) grey values, else measured).

    Returns
    -------
    Side

    Raises
    ------
    InputError
        Missing path, unknown format, unreadable or invalid content.
    """
    profile = _profile_module()
    mopts = {"axis": axis, "bins": bins, "wavelength": wavelength, "connectivity": connectivity}
    if contact_tolerance_um is not None:
        mopts["contact_tolerance_um"] = float(contact_tolerance_um)
    options = {"axis": axis_text(axis), "bins": bins, "wavelength": wavelength, "connectivity": connectivity,
               "contact_tolerance_um": contact_tolerance_um, "threshold": threshold,
               "voxel_size": voxel_size, "segment_options": dict(segment_options or {}), "fov": fov,
               "flatten": flatten, "density": density, "grey_levels": None if grey_levels is None else
               [float(v) for v in grey_levels], "mask": _mask_text(mask),
               "roi_um": None if roi_um is None else [float(v) for v in np.asarray(roi_um, float).reshape(-1)]}
    sample = {"mask": mask, "fov": fov, "roi_um": roi_um}
    label = label or name
    if isinstance(source, ParticleTable):
        result = profile.measure(source, **mopts)
        return Side(name, label, "table", f"<ParticleTable n={len(source)}>", source, result, options=options)
    if isinstance(source, Volume):
        return _load_stack(source, name, label, f"<Volume {source.shape}>", mopts, options, sample)
    path = Path(source)
    kind = _classify_path(path)
    if kind == "run":
        run_meta = read_run_json(path)  # checked before anything else reads the run
        if isinstance(axis, str) and axis.strip().lower() == "auto" and run_meta.get("wall_axis"):
            mopts["axis"] = run_meta["wall_axis"]
        table = run_wall_table(path)
        result = profile.measure(path, **mopts)
        traj = fronts = None
        if trajectory and (path / "trajectory.h5").exists():
            n_frames = profile.open_frames(path).n_frames
            picked = np.unique(np.round(np.linspace(0, n_frames - 1, min(n_frames, max_frames))).astype(int))
            traj = profile.measure_trajectory(path, frames=picked.tolist(),
                                              **{k: v for k, v in mopts.items()
                                                 if k in ("axis", "bins", "wavelength", "contact_tolerance_um")})
        if table.meta.get("front_lo_um") is not None and table.meta.get("front_hi_um") is not None:
            fronts = (float(table.meta["front_lo_um"]), float(table.meta["front_hi_um"]))
        return Side(name, label, "run", str(path), table, result, trajectory=traj, run_meta=run_meta,
                    options=options, fronts_um=fronts)
    if kind == "trajectory":
        raise InputError("a trajectory file: give its run directory (the folder holding run.json) instead",
                         file=path)
    if kind == "table":
        table = read_particles(path)
        result = profile.measure(table, **mopts)
        return Side(name, label, "table", str(path), table, result, options=options)
    from ..io import read_volume

    volume = read_volume(path, voxel_size=voxel_size)
    return _load_stack(volume, name, label, str(path), mopts, options, sample)


def _load_stack(volume: Volume, name, label, source, mopts, options, sample) -> Side:
    """Measure a stack twice on one λ: its voxels (density, connected regions) and its segmented particles,
    both within the sample (``sample``: ``mask``, ``fov``, ``roi_um``; :func:`tomocompare._sample_mask.prepare_stack`)."""
    from .._sample_mask import particles_in_sample, prepare_stack

    profile = _profile_module()
    segment = _segment_module()
    flatten = options.get("flatten") if volume.kind == "grayscale" else None
    vopts = dict(mopts, **sample, flatten=flatten, density=options.get("density", "voxels"),
                 grey_levels=options.get("grey_levels"))
    if volume.kind == "grayscale":
        vopts["threshold"] = options["threshold"]
    voxel_result = profile.measure(volume, orientation=False, **vopts)
    lam = voxel_result.summary.get("wavelength_um")
    # segment what was measured: the same sample, flattened the same way
    to_segment, smask, _ = prepare_stack(volume, **sample, flatten=flatten, grey_levels=options.get("grey_levels"))
    seg = segment.segment(to_segment, **options["segment_options"])
    table = seg.table
    if smask is not None and len(table):
        table = particles_in_sample(table, volume, smask)
    if len(table) == 0:
        raise InputError("segmentation found no particles in the sample (try --seg-threshold or --min-size)",
                         file=source)
    meta = dict(table.meta)
    meta.setdefault("box_um", tuple(volume.box_um()))
    table = ParticleTable(table.to_dict(), source=table.source, meta=meta)
    tmo = dict(mopts, wavelength=lam if lam is not None else mopts["wavelength"])
    if voxel_result.summary.get("axis") not in ("x", "y", "z"):  # the particles along the stack's own normal
        tmo["axis"] = voxel_result.summary["wall_normal"]
    result = profile.measure(table, **tmo)
    options = dict(options, segmentation={k: v for k, v in seg.meta.items() if not isinstance(v, (dict, list))}
                   if isinstance(seg.meta, dict) else {},
                   segmentation_warnings=list(seg.meta.get("warnings") or []) if isinstance(seg.meta, dict) else [])
    return Side(name, label, "stack", source, table, result, volume=volume, labels=seg.labels,
                voxel_result=voxel_result, options=options)
