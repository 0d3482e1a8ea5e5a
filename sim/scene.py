"""Scene definitions: what to simulate, read from TOML (or a dict) and validated.

A scene is a TOML file with these tables (every key optional except where noted;
defaults are the study's model, docs/contracts.md):

.. code-block:: toml

    name = "platelets-18-15"
    seed = 1

    [particles]
    shape = "platelet"          # "platelet" | "cube" | "sphere" (one-sphere bodies, for tests)
    volume_fraction = 0.18      # of the final box, by the table volume (π r² t for platelets)
    # n = 800                   # or a body count instead of volume_fraction
    radius_mean_um = 4.0        # platelet radius distribution (Gaussian), µm
    radius_sd_um = 1.0
    radius_min_um = 1.0         # smaller draws are dropped (truncated Gaussian)
    thickness_um = 1.0          # must equal the sphere diameter (one layer)
    cube_spheres = 4            # spheres per cube edge

    [box]
    size_um = [50.0, 100.0, 50.0]   # x (wall normal: the fronts start at x = 0 and x = size_x), y, z

    [fronts]
    speed_um_s = 15.0           # each front, towards the other

    [model]                     # the study's section 2.4
    sphere_diameter_um = 1.0
    epsilon_J = 4e-20           # sphere–sphere ε(σ/r)^12
    pair_cutoff_um = 1.5
    hamaker_front_J = -3e-21    # sphere–front W(h) = −A R/(6h)
    front_cutoff_um = 0.5       # gap h beyond which W is dropped
    viscosity_Pa_s = 1.8e-3
    temperature_K = 273.0       # 0 → pure viscous drag (no thermal noise)
    density_g_cm3 = 2.26
    critical_velocity_um_s = 35.0   # → δ = √(|A|/(36πη v_c))
    engulfment = "body"         # "body" (default): a body is captured when the fronts' total force on it exceeds
                                # the drag N·6πη(σ/2)·v_c it would feel at v_c: eq. 3's force balance applied to the
                                # rigid body (identical to "sphere" for one sphere or a flat platelet).
                                # "sphere": when any of its spheres is within δ of a front (the study's literal
                                # rule). With free-draining drag a tilted platelet's rim sphere must carry the
                                # body's N·γ·v, so "sphere" engulfs a platelet tilted by only 2° at 15 µm/s at
                                # first touch (measured, benchmarks/results_simulate.md §5a): no compaction.
    thermal_noise = "off"       # Langevin noise at T: "off" (default: drag only; eq. 3's capture is a
                                # deterministic force balance on the measured v_c, and thermal kicks over the
                                # model's few-kT capture barrier would lower the model's v_c) or "on" (the
                                # study's Langevin thermostat literally; docs/model.md)
    side_wall_stiffness_N_m = 1.2e-4

    [integration]
    mass_scale = 1000.0
    timestep_s = 2e-5           # dt/(m·mass_scale/γ) = 0.29; 4e-5 runs 1.8x faster but raises S at the jam by
                                # 0.09 ± 0.02 (8 seeds, benchmarks/results_sim_speed.md): accuracy first
    chunk_steps = 20            # engulfment check every chunk
    stability_check = true      # refuse dt > m/γ and more than 2δ of front travel per chunk (see sim._run)
    neighbor_skin_um = 0.3      # LAMMPS neighbour-list skin (0.1–0.5 σ cost and gave the same; results_simulate §7)

    [initial]
    dilute_fraction = 0.11      # RSA at ≤ this (envelope) fraction, then compressed
    compress_speed_um_s = 40.0

    [output]
    frame_interval_s = 0.05

    [stop]
    max_time_s = 10.0           # safety limit of simulated time
    min_front_gap_um = 1.0
    at_jam = true               # stop once jamming is confirmed (stop_reason "jammed"); false: run on, still record it
    jam_tolerance = 0.02        # φ_free below (1 − this)·max counts as "not rising"
    jam_window_um = 2.5         # ... for as many frames as each front needs to advance this far

Jamming (``[stop]``): per frame, φ_free = volume of the free (not engulfed) bodies whose centre lies between
the fronts / (front gap × cross-section area). The suspension jams only if it was compacted first (max φ_free
> (1 + ``jam_tolerance``)·φ_free at frame 0, reached no earlier than one window after frame 0; else the fronts
engulf it without pushing it denser: no jam).
The jam frame is the first frame where φ_free reaches its maximum; it is confirmed once φ_free has stayed below (1 − ``jam_tolerance``)·max for the last
⌈``jam_window_um`` / (v · frame interval)⌉ frames, or when the fronts met or no free body is left
(:func:`sim.jam_state`). With fronts at rest (v = 0) jamming is not detected.

    [[bodies]]                  # optional explicit bodies instead of a random packing
    shape = "sphere"
    center_um = [1.0, 5.0, 5.0]
    normal = [1.0, 0.0, 0.0]
    radius_um = 0.5

Every bad key or value raises :class:`analysis.InputError` naming the file and the key.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from analysis import InputError

__all__ = ["Scene", "load_scene", "DEFAULTS", "scene_to_toml"]

DEFAULTS: dict = {
    "name": "scene",
    "seed": 1,
    "particles": {"shape": "platelet", "volume_fraction": 0.18, "n": None, "radius_mean_um": 4.0,
                  "radius_sd_um": 1.0, "radius_min_um": 1.0, "thickness_um": 1.0, "cube_spheres": 4},
    "box": {"size_um": [50.0, 100.0, 50.0]},
    "fronts": {"speed_um_s": 15.0},
    "model": {"sphere_diameter_um": 1.0, "epsilon_J": 4e-20, "pair_cutoff_um": 1.5, "hamaker_front_J": -3e-21,
              "front_cutoff_um": 0.5, "viscosity_Pa_s": 1.8e-3, "temperature_K": 273.0, "density_g_cm3": 2.26,
              "critical_velocity_um_s": 35.0, "side_wall_stiffness_N_m": 1.2e-4,
              "engulfment": "body", "thermal_noise": "off"},
    "integration": {"mass_scale": 1000.0, "timestep_s": 2e-5, "chunk_steps": 20, "stability_check": True,
                    "neighbor_skin_um": 0.3},
    "initial": {"dilute_fraction": 0.11, "compress_speed_um_s": 40.0},
    "output": {"frame_interval_s": 0.05},
    "stop": {"max_time_s": 10.0, "min_front_gap_um": 1.0, "at_jam": True, "jam_tolerance": 0.02,
             "jam_window_um": 2.5},
    "bodies": None,
}

_SHAPES = ("platelet", "cube", "sphere")


@dataclass(frozen=True)
class Scene:
    """A validated scene: the parameters of one simulation (public units: µm, s, J, Pa·s, K).

    Build with :func:`load_scene` or :func:`sim.preset`. ``params`` is the full
    nested dict (defaults filled in); the attributes are shortcuts.
    """

    params: dict = field(repr=False)
    source: str | None = None

    @property
    def name(self) -> str:
        return self.params["name"]

    @property
    def seed(self) -> int:
        return self.params["seed"]

    @property
    def shape(self) -> str:
        return self.params["particles"]["shape"]

    @property
    def box_size_um(self) -> tuple[float, float, float]:
        return tuple(self.params["box"]["size_um"])

    @property
    def box_um(self) -> tuple[float, ...]:
        """Final box (x0, x1, y0, y1, z0, z1), µm; the fronts start at x0 and x1."""
        lx, ly, lz = self.box_size_um
        return (0.0, lx, 0.0, ly, 0.0, lz)

    @property
    def front_speed_um_s(self) -> float:
        return self.params["fronts"]["speed_um_s"]

    @property
    def wavelength_um(self) -> float:
        """λ: the initial front separation, µm."""
        return self.box_size_um[0]

    def replace(self, **sections) -> "Scene":
        """A new scene with some keys changed: ``scene.replace(fronts={"speed_um_s": 25})``."""
        raw = copy.deepcopy(self.params)
        for key, value in sections.items():
            if isinstance(value, dict) and isinstance(raw.get(key), dict):
                raw[key].update(value)
            else:
                raw[key] = value
        return load_scene(raw, label=self.source)

    def __repr__(self) -> str:
        p = self.params
        amount = (f"n={p['particles']['n']}" if p["particles"]["n"] is not None
                  else f"volume_fraction={p['particles']['volume_fraction']}")
        return (f"Scene(name={self.name!r}, shape={self.shape!r}, {amount}, box_um={self.box_size_um}, "
                f"speed_um_s={self.front_speed_um_s})")


def _err(source, key, msg):
    return InputError(f"{key}: {msg}", file=source)


def _number(source, key, value, *, positive=False, nonneg=False, integer=False, lo=None, hi=None):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _err(source, key, f"must be a number, got {value!r}")
    if integer and int(value) != value:
        raise _err(source, key, f"must be an integer, got {value!r}")
    if not math.isfinite(value):
        raise _err(source, key, f"must be finite, got {value!r}")
    if positive and not value > 0:
        raise _err(source, key, f"must be > 0, got {value!r}")
    if nonneg and value < 0:
        raise _err(source, key, f"must be >= 0, got {value!r}")
    if lo is not None and value < lo:
        raise _err(source, key, f"must be >= {lo}, got {value!r}")
    if hi is not None and value > hi:
        raise _err(source, key, f"must be <= {hi}, got {value!r}")
    return int(value) if integer else float(value)


def _vector(source, key, value, n=3, **kw):
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise _err(source, key, f"must be a list of {n} numbers, got {value!r}")
    return [_number(source, f"{key}[{i}]", v, **kw) for i, v in enumerate(value)]


def _merge(source, raw: dict) -> dict:
    out = copy.deepcopy(DEFAULTS)
    for key, value in raw.items():
        if key not in DEFAULTS:
            raise _err(source, key, f"unknown key; known: {sorted(DEFAULTS)}")
        if isinstance(DEFAULTS[key], dict):
            if not isinstance(value, dict):
                raise _err(source, f"[{key}]", f"must be a table, got {value!r}")
            for sub, v in value.items():
                if sub not in DEFAULTS[key]:
                    raise _err(source, f"[{key}] {sub}", f"unknown key; known: {sorted(DEFAULTS[key])}")
                out[key][sub] = v
        else:
            out[key] = value
    return out


def _validate(source, p: dict) -> dict:
    if not isinstance(p["name"], str) or not p["name"]:
        raise _err(source, "name", f"must be a non-empty string, got {p['name']!r}")
    p["seed"] = _number(source, "seed", p["seed"], integer=True, nonneg=True)
    pa = p["particles"]
    if pa["shape"] not in _SHAPES:
        raise _err(source, "[particles] shape", f"must be one of {list(_SHAPES)}, got {pa['shape']!r}")
    if pa["n"] is not None:
        pa["n"] = _number(source, "[particles] n", pa["n"], integer=True, nonneg=True)
        pa["volume_fraction"] = None
    elif pa["volume_fraction"] is not None:
        pa["volume_fraction"] = _number(source, "[particles] volume_fraction", pa["volume_fraction"], nonneg=True,
                                        hi=0.6)
    for k in ("radius_mean_um", "thickness_um", "radius_min_um"):
        pa[k] = _number(source, f"[particles] {k}", pa[k], positive=True)
    pa["radius_sd_um"] = _number(source, "[particles] radius_sd_um", pa["radius_sd_um"], nonneg=True)
    pa["cube_spheres"] = _number(source, "[particles] cube_spheres", pa["cube_spheres"], integer=True, lo=2, hi=12)
    p["box"]["size_um"] = _vector(source, "[box] size_um", p["box"]["size_um"], positive=True)
    p["fronts"]["speed_um_s"] = _number(source, "[fronts] speed_um_s", p["fronts"]["speed_um_s"], nonneg=True)
    m = p["model"]
    for k in ("sphere_diameter_um", "epsilon_J", "pair_cutoff_um", "front_cutoff_um", "viscosity_Pa_s",
              "density_g_cm3", "critical_velocity_um_s", "side_wall_stiffness_N_m"):
        m[k] = _number(source, f"[model] {k}", m[k], positive=True)
    m["temperature_K"] = _number(source, "[model] temperature_K", m["temperature_K"], nonneg=True)
    if m["engulfment"] not in ("sphere", "body"):
        raise _err(source, "[model] engulfment", f"must be 'sphere' or 'body', got {m['engulfment']!r}")
    if m["thermal_noise"] not in ("on", "off"):
        raise _err(source, "[model] thermal_noise", f"must be 'on' or 'off', got {m['thermal_noise']!r}")
    m["hamaker_front_J"] = _number(source, "[model] hamaker_front_J", m["hamaker_front_J"])
    if m["hamaker_front_J"] >= 0:
        raise _err(source, "[model] hamaker_front_J",
                   f"must be negative (a repulsive front; the study uses -3e-21 J), got {m['hamaker_front_J']!r}")
    if m["pair_cutoff_um"] <= m["sphere_diameter_um"]:
        raise _err(source, "[model] pair_cutoff_um", f"must exceed sphere_diameter_um = {m['sphere_diameter_um']}")
    if abs(pa["thickness_um"] - m["sphere_diameter_um"]) > 1e-9 and pa["shape"] == "platelet":
        raise _err(source, "[particles] thickness_um",
                   f"platelets are one sphere layer: must equal [model] sphere_diameter_um = {m['sphere_diameter_um']}")
    it = p["integration"]
    it["mass_scale"] = _number(source, "[integration] mass_scale", it["mass_scale"], lo=1.0)
    it["timestep_s"] = _number(source, "[integration] timestep_s", it["timestep_s"], positive=True, hi=1e-3)
    it["chunk_steps"] = _number(source, "[integration] chunk_steps", it["chunk_steps"], integer=True, lo=1)
    it["neighbor_skin_um"] = _number(source, "[integration] neighbor_skin_um", it["neighbor_skin_um"], positive=True,
                                     hi=m["sphere_diameter_um"])
    if not isinstance(it.get("stability_check", True), bool):
        raise _err(source, "[integration] stability_check", f"must be true or false, got {it['stability_check']!r}")
    ini = p["initial"]
    ini["dilute_fraction"] = _number(source, "[initial] dilute_fraction", ini["dilute_fraction"], positive=True,
                                     hi=0.3)
    ini["compress_speed_um_s"] = _number(source, "[initial] compress_speed_um_s", ini["compress_speed_um_s"],
                                         positive=True)
    p["output"]["frame_interval_s"] = _number(source, "[output] frame_interval_s", p["output"]["frame_interval_s"],
                                              positive=True)
    st = p["stop"]
    st["max_time_s"] = _number(source, "[stop] max_time_s", st["max_time_s"], positive=True)
    st["min_front_gap_um"] = _number(source, "[stop] min_front_gap_um", st["min_front_gap_um"], nonneg=True)
    if not isinstance(st["at_jam"], bool):
        raise _err(source, "[stop] at_jam", f"must be true or false, got {st['at_jam']!r}")
    st["jam_tolerance"] = _number(source, "[stop] jam_tolerance", st["jam_tolerance"], nonneg=True, hi=0.5)
    st["jam_window_um"] = _number(source, "[stop] jam_window_um", st["jam_window_um"], positive=True)
    if p["bodies"] is not None:
        if not isinstance(p["bodies"], list):
            raise _err(source, "[[bodies]]", "must be an array of tables")
        bodies = []
        for i, b in enumerate(p["bodies"]):
            key = f"[[bodies]] #{i + 1}"
            if not isinstance(b, dict):
                raise _err(source, key, f"must be a table, got {b!r}")
            unknown = set(b) - {"shape", "center_um", "normal", "radius_um"}
            if unknown:
                raise _err(source, f"{key} {sorted(unknown)[0]}",
                           "unknown key; known: ['center_um', 'normal', 'radius_um', 'shape']")
            shape = b.get("shape", pa["shape"])
            if shape not in _SHAPES:
                raise _err(source, f"{key} shape", f"must be one of {list(_SHAPES)}, got {shape!r}")
            if "center_um" not in b:
                raise _err(source, f"{key} center_um", "missing")
            nrm = _vector(source, f"{key} normal", b.get("normal", [0.0, 0.0, 1.0]))
            if math.hypot(*nrm) == 0:
                raise _err(source, f"{key} normal", "has zero length")
            bodies.append({"shape": shape, "center_um": _vector(source, f"{key} center_um", b["center_um"]),
                           "normal": nrm,
                           "radius_um": _number(source, f"{key} radius_um", b.get("radius_um", pa["radius_mean_um"]),
                                                positive=True)})
        p["bodies"] = bodies
    elif pa["n"] is None and pa["volume_fraction"] is None:
        raise _err(source, "[particles]", "give volume_fraction or n (or explicit [[bodies]])")
    return p


def load_scene(source, *, label: str | None = None) -> Scene:
    """Read and validate a scene.

    Parameters
    ----------
    source : str, Path or dict
        A TOML file, or the same structure as a dict.
    label : str, optional
        Name used in error messages for a dict source.

    Returns
    -------
    Scene

    Raises
    ------
    InputError
        Missing/unparsable file, unknown key, or a bad value (naming the file and the key).
    """
    if isinstance(source, Scene):
        return source
    if isinstance(source, dict):
        raw = copy.deepcopy(source)
    else:
        path = Path(source)
        label = str(path)
        if not path.exists():
            raise InputError("no such scene file", file=path)
        try:
            raw = tomllib.loads(path.read_bytes().decode("utf-8"))
        except UnicodeDecodeError as exc:
            raise InputError(f"not UTF-8 text (byte offset {exc.start}): a scene is a TOML text file",
                             file=path) from None
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"not valid TOML: {exc}", file=path) from None
        except OSError as exc:
            raise InputError(f"cannot read: {exc.strerror}", file=path) from None
    if not isinstance(raw, dict):
        raise InputError(f"a scene must be a table, got {type(raw).__name__}", file=label)
    return Scene(params=_validate(label, _merge(label, raw)), source=label)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def scene_to_toml(scene: Scene) -> str:
    """The scene as TOML text (``load_scene`` of it gives the same scene)."""
    p = scene.params
    lines = [f"name = {_toml_value(p['name'])}", f"seed = {p['seed']}", ""]
    for key, value in p.items():
        if isinstance(value, dict):
            lines.append(f"[{key}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in value.items() if v is not None]
            lines.append("")
    for b in p["bodies"] or []:
        lines.append("[[bodies]]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in b.items()]
        lines.append("")
    return "\n".join(lines)
