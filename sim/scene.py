"""Scene definitions: what to simulate, read from TOML (or a dict) and validated.

The scene schema is declared once, in :data:`SCHEMA` (one :class:`Key` per key: its default, its
constraint and its description); the defaults (:data:`DEFAULTS`), the validation, the TOML
reference below and the version (:data:`SCHEMA_VERSION`, written as ``schema_version`` into every
scene.toml and run.json ``scene``) all come from it. A scene is a TOML file with these tables
(every key optional except where noted; defaults are the study's model, docs/contracts.md):

.. code-block:: toml

{reference}

Jamming (``[stop]``): per frame, φ_free = volume of the free (not engulfed) bodies whose centre lies between
the fronts / (front gap × cross-section area). The suspension jams only if it was compacted first (max φ_free
> (1 + ``jam_tolerance``)·φ_free at frame 0, reached no earlier than one window after frame 0 and, with
``jam_rule = "sustained"`` (default), above that level over the window that ends at the maximum; else the
fronts engulf it without pushing it denser: no jam).
The jam frame is the first frame where φ_free reaches its maximum; it is confirmed once φ_free has stayed below
(1 − ``jam_tolerance``)·max for the last ⌈``jam_window_um`` / (v · frame interval)⌉ frames, or when the fronts
met or no free body is left (:func:`sim.jam_state`). With fronts at rest (v = 0) jamming is not detected.

.. code-block:: toml

    [[bodies]]                  # optional explicit bodies instead of a random packing
    shape = "sphere"
    center_um = [1.0, 5.0, 5.0]
    normal = [1.0, 0.0, 0.0]
    radius_um = 0.5

Versions: a scene without ``schema_version`` (every scene file written by hand, and the run.json of
runs made before versions existed) is version 1 and is migrated on reading (:data:`MIGRATIONS`), so
an old run resumes: keys it lacks take today's defaults, values it may hold that are no longer valid
are translated. A version newer than this toolkit's is refused.

Every bad key or value raises :class:`analysis.InputError` naming the file and the key.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from analysis import InputError

from ._drag import DRAG_MODELS
from ._jam import JAM_RULES

__all__ = ["Scene", "load_scene", "DEFAULTS", "scene_to_toml", "SCHEMA", "SCHEMA_VERSION", "Key", "MIGRATIONS",
           "schema_reference"]

#: Version of the scene layout this toolkit writes (``schema_version``); older ones are migrated.
SCHEMA_VERSION = 2

_SHAPES = ("platelet", "cube", "sphere")


@dataclass(frozen=True)
class Key:
    """One scene key: where it sits, its default, what it must be and what it means.

    ``kind`` is ``number`` (float), ``integer``, ``choice`` (one of ``choices``), ``bool``, ``name``
    (a non-empty string), ``vector`` (3 numbers) or ``bodies`` (the ``[[bodies]]`` array).
    ``positive``/``nonneg``/``lo``/``hi`` bound numbers (``hi`` may name another key,
    ``"section.key"``, validated before this one); ``optional``: None is allowed (and is the
    "not given" value). ``doc``: the comment of the TOML reference (lines of it).
    """

    section: str | None
    name: str
    default: object
    kind: str = "number"
    doc: str = ""
    positive: bool = False
    nonneg: bool = False
    lo: float | None = None
    hi: float | str | None = None
    choices: tuple = ()
    optional: bool = False
    example: object = None

    @property
    def label(self) -> str:
        return self.name if self.section is None else f"[{self.section}] {self.name}"


K = Key
#: The scene schema: every key, in the order of the TOML reference and of validation.
SCHEMA: tuple[Key, ...] = (
    K(None, "schema_version", SCHEMA_VERSION, "integer",
      "layout version (written by the toolkit; absent = 1, migrated)",
      lo=1, hi=SCHEMA_VERSION),
    K(None, "name", "scene", "name", "a label for the run"),
    K(None, "seed", 1, "integer", "random placement (and noise) seed", nonneg=True),
    K("particles", "shape", "platelet", "choice", '"platelet" | "cube" | "sphere" (one-sphere bodies, for tests)',
      choices=_SHAPES),
    K("particles", "volume_fraction", 0.18, doc="of the final box, by the table volume (π r² t for platelets)",
      nonneg=True, hi=0.6, optional=True),
    K("particles", "n", None, "integer", "or a body count instead of volume_fraction", nonneg=True, optional=True,
      example=800),
    K("particles", "radius_mean_um", 4.0, doc="platelet radius distribution (Gaussian), µm", positive=True),
    K("particles", "radius_sd_um", 1.0, nonneg=True),
    K("particles", "radius_min_um", 1.0, doc="smaller draws are dropped (truncated Gaussian)", positive=True),
    K("particles", "thickness_um", 1.0, doc="must equal the sphere diameter (one layer)", positive=True),
    K("particles", "cube_spheres", 4, "integer", "spheres per cube edge", lo=2, hi=12),
    K("box", "size_um", [50.0, 100.0, 50.0], "vector",
      "x (wall normal: the fronts start at x = 0 and x = size_x), y, z", positive=True),
    K("fronts", "speed_um_s", 15.0, doc="each front, towards the other", nonneg=True),
    K("model", "sphere_diameter_um", 1.0, doc="the study's section 2.4", positive=True),
    K("model", "epsilon_J", 4e-20, doc="sphere–sphere ε(σ/r)^12", positive=True),
    K("model", "pair_cutoff_um", 1.5, doc="must exceed sphere_diameter_um", positive=True),
    K("model", "hamaker_front_J", -3e-21, doc="sphere–front W(h) = −A R/(6h); negative (a repulsive front)"),
    K("model", "front_cutoff_um", 0.5, doc="gap h beyond which W is dropped", positive=True),
    K("model", "viscosity_Pa_s", 1.8e-3, positive=True),
    K("model", "temperature_K", 273.0, doc="0 → pure viscous drag (no thermal noise)", nonneg=True),
    K("model", "density_g_cm3", 2.26, positive=True),
    K("model", "critical_velocity_um_s", 35.0, doc="→ δ = √(|A|/(36πη v_c))", positive=True),
    K("model", "side_wall_stiffness_N_m", 1.2e-4, positive=True),
    K("model", "engulfment", "body", "choice",
      '"body" (default): a body is captured when the fronts\' total force on it exceeds\n'
      "the drag N·6πη(σ/2)·v_c it would feel at v_c: eq. 3's force balance applied to the\n"
      'rigid body (identical to "sphere" for one sphere or a flat platelet).\n'
      '"sphere": when any of its spheres is within δ of a front (the study\'s literal\n'
      "rule). With free-draining drag a tilted platelet's rim sphere must carry the\n"
      "body's N·γ·v, so \"sphere\" engulfs a platelet tilted by only 2° at 15 µm/s at\n"
      "first touch (measured, benchmarks/results_simulate.md §5a): no compaction.", choices=("sphere", "body")),
    K("model", "thermal_noise", "off", "choice",
      'Langevin noise at T: "off" (default: drag only; eq. 3\'s capture is a\n'
      "deterministic force balance on the measured v_c, and thermal kicks over the\n"
      "model's few-kT capture barrier would lower the model's v_c) or \"on\" (the\n"
      "study's Langevin thermostat literally; docs/model.md)", choices=("on", "off")),
    K("model", "drag", "free_draining", "choice",
      '"free_draining" (default: the study\'s Langevin drag 6πη(σ/2) on every sphere; a\n'
      "body of N spheres drags N times one sphere, 8.6x the solid disk for R = 4 µm) or\n"
      '"stokes" (the body drags like the solid it stands for: a disk 12ηR translating,\n'
      "32ηR³/3 rotating; a cube as its hydrodynamic-radius sphere; sim._drag,\n"
      "docs/model.md). The body rule's limit is the body's own drag at v_c either way.",
      choices=DRAG_MODELS),
    K("model", "lateral_boundaries", "walls", "choice",
      '"walls" (default: harmonic side walls at y and z, the study\'s: "software\n'
      'limitations do not allow a periodic condition with rigid body assemblies") or\n'
      '"periodic" (y and z periodic in production, as a wall extends laterally in a\n'
      "real sample; the start is still compressed between walls; docs/model.md)",
      choices=("walls", "periodic")),
    K("integration", "mass_scale", 1000.0, lo=1.0),
    K("integration", "timestep_s", 2e-5,
      doc="dt/(m·mass_scale/γ) = 0.29; 4e-5 runs 1.8x faster but raises S at the jam by\n"
      "0.09 ± 0.02 (8 seeds, benchmarks/results_sim_speed.md): accuracy first", positive=True, hi=1e-3),
    K("integration", "chunk_steps", 20, "integer", "engulfment check every chunk", lo=1),
    K("integration", "stability_check", True, "bool",
      "refuse dt > m/γ and more than 2δ of front travel per chunk (see sim._run)"),
    K("integration", "neighbor_skin_um", 0.3,
      doc="LAMMPS neighbour-list skin (0.1–0.5 σ cost and gave the same; results_simulate §7)",
      positive=True, hi="model.sphere_diameter_um"),
    K("initial", "dilute_fraction", 0.11, doc="RSA at ≤ this (envelope) fraction, then compressed", positive=True,
      hi=0.3),
    K("initial", "compress_speed_um_s", 40.0, positive=True),
    K("initial", "compress_timestep_factor", 2.0,
      doc="compression step = this × timestep_s, ≤ 0.58 m·mass_scale/γ: it only prepares the\n"
      "start (benchmarks/results_sim_speed.md: the same jam within seed noise)", positive=True, hi=10.0),
    K("output", "frame_interval_s", 0.05, positive=True),
    K("output", "checkpoint_every_frames", 10, "integer",
      "restart file + checkpoint (and the reload that makes --resume bit-exact) every this many frames;\n"
      "between them the run integrates on in memory: 1.28x faster than 1 (benchmarks/results_simulate.md §1);\n"
      "part of the scene (a reload re-sorts the atoms: the frames change at round-off); a resume redoes up\n"
      "to this many - 1 frames", lo=1),
    K("stop", "max_time_s", 10.0, doc="safety limit of simulated time", positive=True),
    K("stop", "min_front_gap_um", 1.0, nonneg=True),
    K("stop", "at_jam", True, "bool",
      'stop once jamming is confirmed (stop_reason "jammed"); false: run on, still record it'),
    K("stop", "jam_tolerance", 0.02, doc='φ_free below (1 − this)·max counts as "not rising"', nonneg=True, hi=0.5),
    K("stop", "jam_rule", "sustained", "choice",
      "compaction before a jam: \"sustained\" = φ_free above (1 + jam_tolerance)·start over the window\n"
      "that ends at its maximum; \"peak\" = only the maximum's height and position (sim._jam)",
      choices=JAM_RULES),
    K("stop", "jam_window_um", 2.5, doc="... for as many frames as each front needs to advance this far",
      positive=True),
    K(None, "bodies", None, "bodies", "optional explicit bodies instead of a random packing (below)", optional=True),
)
del K


def _defaults() -> dict:
    out: dict = {}
    for key in SCHEMA:
        (out if key.section is None else out.setdefault(key.section, {}))[key.name] = copy.deepcopy(key.default)
    return {k: out[k] for k in dict.fromkeys(key.section or key.name for key in SCHEMA)}


#: Every key's default, as the nested dict of ``Scene.params`` (derived from :data:`SCHEMA`).
DEFAULTS: dict = _defaults()


def schema_reference() -> str:
    """The TOML reference of :data:`SCHEMA`: every key at its default, commented (the module docstring's)."""
    lines, section, width = [], None, 28
    for key in SCHEMA:
        if key.kind == "bodies" or key.name == "schema_version":
            continue
        if key.section != section:
            section = key.section
            lines += ["", f"[{section}]"]
        value = (f"# {key.name} = {_toml_value(key.example)}" if key.default is None
                 else f"{key.name} = {_toml_value(key.default)}")
        doc = key.doc.splitlines() or [""]
        head = value if not doc[0] else value.ljust(width - 1) + " # " + doc[0]
        lines.append(head)
        lines += [" " * width + "# " + d for d in doc[1:]]
    return "\n".join("    " + line if line else "" for line in lines)


def _v1_to_v2(raw: dict) -> dict:
    """Version 1 (no ``schema_version``) → 2: ``[model] thermal_noise = "auto"`` (kept noise unless the smallest
    body's capture barrier exceeded 20 kT: on for every preset) becomes ``"on"``; absent keys take the defaults."""
    model = raw.get("model")
    if isinstance(model, dict) and model.get("thermal_noise") == "auto":
        raw["model"] = {**model, "thermal_noise": "on"}
    return raw


#: Migrations of older scene layouts: version → function of the raw dict giving the next version's.
MIGRATIONS = {1: _v1_to_v2}


def _migrate(source, raw: dict) -> dict:
    version = raw.get("schema_version", 1)
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= SCHEMA_VERSION:
        raise _err(source, "schema_version", f"this toolkit reads scene versions 1 to {SCHEMA_VERSION}, got {version!r}"
                   + (" (a newer toolkit wrote it)" if isinstance(version, int) and version > SCHEMA_VERSION else ""))
    while version < SCHEMA_VERSION:
        raw = MIGRATIONS[version](raw)
        version += 1
    raw["schema_version"] = SCHEMA_VERSION
    return raw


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


def _value(source, key: Key, value, p: dict):
    """``value`` of ``key`` checked against its declaration (numbers as float or int)."""
    if value is None and key.optional:
        return None
    if key.kind == "name":
        if not isinstance(value, str) or not value:
            raise _err(source, key.label, f"must be a non-empty string, got {value!r}")
        return value
    if key.kind == "bool":
        if not isinstance(value, bool):
            raise _err(source, key.label, f"must be true or false, got {value!r}")
        return value
    if key.kind == "choice":
        if value not in key.choices:
            options = (" or ".join(repr(c) for c in key.choices) if len(key.choices) == 2
                       else f"one of {list(key.choices)}")
            raise _err(source, key.label, f"must be {options}, got {value!r}")
        return value
    if key.kind == "bodies":
        return _bodies(source, value, p["particles"])
    hi = key.hi
    if isinstance(hi, str):
        section, name = hi.split(".")
        hi = p[section][name]
    bounds = dict(positive=key.positive, nonneg=key.nonneg, lo=key.lo, hi=hi)
    if key.kind == "vector":
        return _vector(source, key.label, value, **bounds)
    return _number(source, key.label, value, integer=key.kind == "integer", **bounds)


def _bodies(source, value, pa: dict) -> list:
    if not isinstance(value, list):
        raise _err(source, "[[bodies]]", "must be an array of tables")
    bodies = []
    for i, b in enumerate(value):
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
    return bodies


def _validate(source, p: dict) -> dict:
    """Every key of :data:`SCHEMA` checked in turn, then the rules that join several keys."""
    for key in SCHEMA:
        where = p if key.section is None else p[key.section]
        if key.name == "volume_fraction" and where["n"] is not None:
            where["volume_fraction"] = None  # a count replaces the fraction
        where[key.name] = _value(source, key, where[key.name], p)
    pa, m = p["particles"], p["model"]
    if m["hamaker_front_J"] >= 0:
        raise _err(source, "[model] hamaker_front_J",
                   f"must be negative (a repulsive front; the study uses -3e-21 J), got {m['hamaker_front_J']!r}")
    if m["pair_cutoff_um"] <= m["sphere_diameter_um"]:
        raise _err(source, "[model] pair_cutoff_um", f"must exceed sphere_diameter_um = {m['sphere_diameter_um']}")
    if abs(pa["thickness_um"] - m["sphere_diameter_um"]) > 1e-9 and pa["shape"] == "platelet":
        raise _err(source, "[particles] thickness_um",
                   f"platelets are one sphere layer: must equal [model] sphere_diameter_um = {m['sphere_diameter_um']}")
    if p["bodies"] is None and pa["n"] is None and pa["volume_fraction"] is None:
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
        ``params`` at :data:`SCHEMA_VERSION` (older layouts migrated, :data:`MIGRATIONS`).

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
    return Scene(params=_validate(label, _merge(label, _migrate(label, raw))), source=label)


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
    lines = [f"schema_version = {p['schema_version']}", f"name = {_toml_value(p['name'])}", f"seed = {p['seed']}", ""]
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


if __doc__:  # None under python -OO
    __doc__ = __doc__.replace("{reference}", schema_reference())
