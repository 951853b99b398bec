"""Typed, validated configuration of the peg-in-hole simulation (SI units throughout).

The built-in defaults are the dataclass fields below: the paper's parameters (Jha et al.,
"Experiment Details"). Each field carries its unit, a one-line doc and its range constraint as
field metadata (see `key`); the YAML dump, the `pih config` table and the per-key checks are all
derived from that metadata, and only the checks that relate several keys (or a tuple's
elements) are written out, in `_check_relations`. `configs/paper.yaml` is a commented dump of the
defaults (`dump_defaults`); nothing reads it unless it is passed as a config file, and
tests/test_config.py keeps it equal to the dataclasses. One `PegInHoleConfig` is built at the
edge (from the defaults, a YAML file or dict, and keyword overrides), validated once with
messages that name the key, and then passed around as a typed object.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml


class ConfigError(ValueError):
    """An impossible or malformed configuration; the message names the offending key."""


# Declarative range constraints a field may carry: name -> (holds(value, arg), description).
# The description is what follows "must be" in the error message.
_CONSTRAINTS: dict[str, tuple[Callable[[Any, Any], bool], Callable[[Any], str]]] = {
    "gt": (lambda v, bound: v > bound, lambda bound: f"> {bound}"),
    "ge": (lambda v, bound: v >= bound, lambda bound: f">= {bound}"),
    "open_unit_interval": (lambda v, _: 0 < v < 1, lambda _: "in the open interval (0, 1)"),
    "one_of": (lambda v, choices: v in choices, lambda choices: f"one of {choices}"),
    "multiple_of": (lambda v, n: v % n == 0, lambda n: f"a multiple of {n}"),
}


def key(default: Any, unit: str, doc: str, **check: Any) -> Any:
    """A config field: its default, unit (SI: m, N, N·m, s, ...; "1" = dimensionless), a
    one-line doc and its range constraints, e.g. ``key(0.5, "1", "...", open_unit_interval=True)``
    or ``key(48, "count", "...", ge=8, multiple_of=4)`` (names from `_CONSTRAINTS`)."""
    unknown = set(check) - set(_CONSTRAINTS)
    if unknown:
        raise TypeError(f"unknown constraint(s) {sorted(unknown)}")
    return field(default=default, metadata={"unit": unit, "doc": doc, "check": check})


APPROACH_MODES = ("dmp", "hover")
CONTACT_MODELS = ("reference", "fast")
STOP_RULES = ("converged", "contact_time")
EMBODIMENTS = ("cartesian", "panda")


@dataclass(frozen=True)
class GeometryConfig:
    """Peg and hole shapes. The bore is a ring of `ring_segments` convex wedge meshes over a
    floor (MuJoCo collides convex shapes only, so a concave bore has to be assembled from convex
    pieces; see `peg_env.scene`)."""

    peg_radius_m: float = key(0.010, "m", "peg radius (paper: 20 mm peg)", gt=0)
    radial_clearance_m: float = key(0.001, "m", "hole radius minus peg radius (paper: 22 mm hole)",
                                    gt=0)
    peg_length_m: float = key(0.050, "m", "peg length below the F/T sensor site", gt=0)
    peg_mass_kg: float = key(0.10, "kg", "peg mass (weight tared away by the sensor)", gt=0)
    hole_depth_m: float = key(0.025, "m", "from the top surface to the hole floor", gt=0)
    chamfer_m: float = key(0.0, "m", "45-degree chamfer leg on the hole's rim (0 = sharp edge)",
                           ge=0)
    ring_segments: int = key(48, "count", "convex wall wedges around the bore", ge=8,
                             multiple_of=4)
    surface_outer_radius_m: float = key(0.045, "m", "outer radius of the flat top surface", gt=0)
    friction: float = key(0.3, "1", "Coulomb sliding friction coefficient peg/hole", ge=0)
    hole_tilt_rad: float = key(0.0, "rad", "hole axis tilted from world z by this (the approach "
                               "stays along -z)", ge=0)
    hole_tilt_direction_rad: float = key(0.0, "rad", "azimuth from +x toward which the hole "
                                         "axis leans")
    grasp_offset_m: tuple[float, float] = key(
        (0.0, 0.0), "m", "peg axis off the sensor axis, x y in the flange frame (fixed: a "
        "calibration error)")
    grasp_tilt_rad: float = key(0.0, "rad", "peg axis tilted in the gripper by this (fixed)",
                                ge=0)
    grasp_tilt_direction_rad: float = key(0.0, "rad", "azimuth from +x toward which the peg "
                                          "axis (tip to sensor) leans")

    @property
    def hole_radius_m(self) -> float:
        return self.peg_radius_m + self.radial_clearance_m


@dataclass(frozen=True)
class WristConfig:
    """Cartesian compliant wrist standing in for the industrial arm's stiffness controller."""

    stiffness_n_per_m: tuple[float, float, float] = key(
        (10000.0, 10000.0, 2000.0), "N/m", "Kx Ky Kz")
    rotational_stiffness_nm_per_rad: float = key(20000.0, "N·m/rad",
                                                 "each axis; stiff vs contact", gt=0)
    damping_ratio: float = key(1.0, "1", "of each translational and rotational axis "
                               "(1 = critical)", gt=0)
    flange_mass_kg: float = key(0.5, "kg", "apparent mass of the arm at the flange", gt=0)
    rotational_armature_kg_m2: float = key(1.0e-2, "kg·m²",
                                           "apparent rotational inertia of the arm", ge=0)
    control_rate_hz: float = key(280.0, "Hz", "paper: the robot's default control rate", gt=0)
    substeps: int = key(4, "count", "physics steps per control tick "
                        "(timestep = 1/(rate*substeps))", ge=1)
    pose_repeatability_m: float = key(0.0, "m", "± pose repeatability (3σ): each lateral move "
                                      "lands N(0, (r/3)²) per axis off its target (paper robot: "
                                      "3e-5)", ge=0)
    embodiment: str = key("cartesian", "choice", "what carries the sensor and the peg: "
                          "'cartesian' (this compliant 6-DoF chain hung from the world) or "
                          "'panda' (a Franka Panda under joint impedance, needs the [arm] extra; "
                          "flange_mass_kg and rotational_armature_kg_m2 then do not apply)",
                          one_of=EMBODIMENTS)
    arm_base_xyz_m: tuple[float, float, float] = key(
        (-0.5, 0.0, -0.1), "m", "embodiment 'panda': the arm's base relative to the nominal "
        "hole's top centre (the hole sits on a table in front of it)")

    @property
    def control_dt_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def timestep_s(self) -> float:
        return 1.0 / (self.control_rate_hz * self.substeps)


@dataclass(frozen=True)
class ContactConfig:
    """MuJoCo contact model parameters, chosen by measurement (see tests/test_physics.py)."""

    solref_timeconst_s: float = key(0.002, "s", "contact spring time constant (>= 2 timesteps)",
                                    gt=0)
    solref_dampratio: float = key(1.0, "1", "contact damping ratio", gt=0)
    solimp: tuple[float, float, float] = key(
        (0.95, 0.99, 0.0005), "1, 1, m", "solver impedance dmin, dmax, width")
    impratio: float = key(1.0, "1", "frictional-to-normal impedance ratio (elliptic cones)",
                          ge=1)
    margin_m: float = key(5e-6, "m", "contact detection margin per geom; a pair touches at "
                          "twice it, so parts rest 2×margin apart (0 let a face landing across "
                          "a wedge seam keep bogus lateral force: tests/test_physics.py)", ge=0)
    ccd_tolerance: float = key(1e-10, "m", "convex collider tolerance "
                               "(1e-6 gave bogus deep contacts)", gt=0)
    ccd_iterations: int = key(200, "count", "convex collider iteration cap", ge=1)
    model: str = key("reference", "choice", "contact geometry: 'reference' (the wedge meshes "
                     "themselves) or 'fast' (capsule spokes and bore boxes, measured equivalent "
                     "on a flat rim: results/CONTACT_EQUIVALENCE.md)", one_of=CONTACT_MODELS)


@dataclass(frozen=True)
class SensorConfig:
    """Wrist force/torque sensor. Noise is drawn from the env's RNG (MuJoCo's own sensor `noise`
    attribute is not applied by the simulator)."""

    force_noise_std_n: float = key(0.0, "N", "Gaussian noise per force component (Fz too, "
                                   "unless fz_noise_std_n is set)", ge=0)
    torque_noise_std_nm: float = key(0.0, "N·m", "Gaussian noise per torque component (Mz "
                                     "too, unless mz_noise_std_nm is set)", ge=0)
    lowpass_cutoff_hz: float = key(0.0, "Hz", "first-order low-pass cutoff (0 = no filter)",
                                   ge=0)
    force_drift_n_per_sqrt_s: float = key(0.0, "N/√s", "bias random walk per force component "
                                          "after the tare: std rate·√t", ge=0)
    torque_drift_nm_per_sqrt_s: float = key(0.0, "N·m/√s", "bias random walk per torque "
                                            "component after the tare: std rate·√t", ge=0)
    force_resolution_n: float = key(0.0, "N", "quantisation step of each force (0 = none)", ge=0)
    torque_resolution_nm: float = key(0.0, "N·m", "quantisation step of each torque (0 = none)",
                                      ge=0)
    fz_noise_std_n: float = key(0.0, "N", "Fz's own Gaussian noise, for sensors whose axial "
                                "channel differs (0 = force_noise_std_n)", ge=0)
    mz_noise_std_nm: float = key(0.0, "N·m", "Mz's own Gaussian noise (0 = torque_noise_std_nm)",
                                 ge=0)
    sample_rate_hz: float = key(0.0, "Hz", "the sensor's own output rate: the control loop reads "
                                "its last sample, held (zero-order hold); 0 = a fresh sample "
                                "every control tick", ge=0)

    def noise_std(self) -> tuple[float, float, float, float, float, float]:
        """Per-component noise std [Fx, Fy, Fz (N), Mx, My, Mz (N·m)], the axial overrides
        applied."""
        f, m = self.force_noise_std_n, self.torque_noise_std_nm
        return (f, f, self.fz_noise_std_n or f, m, m, self.mz_noise_std_nm or m)


@dataclass(frozen=True)
class GACConfig:
    """Generalized accommodation controller, paper Eq. (1); steady force f = v(1-γ)/K_a."""

    approach_speed_m_per_s: float = key(0.020, "m/s", "reference velocity v along the approach "
                                        "axis", gt=0)
    gamma: float = key(0.5, "1", "discount of the force integral",
                       open_unit_interval=True)
    accommodation_gain_m_per_n_s: float = key(2.0e-3, "m/(N·s)", "K_a on the approach axis",
                                              gt=0)
    all_axes: bool = key(False, "bool", "GAC on x, y, z instead of z only "
                         "(rotation stays stiff)")


@dataclass(frozen=True)
class ProbeConfig:
    """One quasi-static contact probe: GAC descent until the wrench settles or the peg inserts."""

    hover_height_m: float = key(0.002, "m", "peg tip above the top surface at the probe start",
                                gt=0)
    convergence_window_s: float = key(0.15, "s", "window of the quasi-steady test and wrench "
                                      "mean", gt=0)
    force_tolerance_n: float = key(0.01, "N", "max drift of each force's half-window mean", gt=0)
    torque_tolerance_nm: float = key(0.0002, "N·m", "max drift of each moment's half-window "
                                     "mean", gt=0)
    min_contact_force_n: float = key(0.5, "N", "|Fz| needed before a probe can count as "
                                     "converged", gt=0)
    settle_time_constants: float = key(5.0, "1", "GAC time constants in contact before "
                                       "convergence", ge=0)
    timeout_s: float = key(30.0, "s", "time cap of one probe (the paper recorded 30 s)", gt=0)
    move_speed_m_per_s: float = key(0.05, "m/s", "speed of retract and lateral repositioning "
                                    "moves", gt=0)
    settle_time_s: float = key(0.05, "s", "dwell after a repositioning move before probing",
                               ge=0)
    stop_rule: str = key("converged", "choice", "what ends a probe in contact: 'converged' "
                         "(quasi-steady wrench) or 'contact_time' (contact_time_s after first "
                         "contact)", one_of=STOP_RULES)
    contact_time_s: float = key(0.05, "s", "with stop_rule 'contact_time': probe length after "
                                "first contact", gt=0)
    contact_window_s: float = key(0.01, "s", "with stop_rule 'contact_time': the reported "
                                  "wrench is the mean over this last stretch", gt=0)
    transient_segments: int = key(4, "count", "equal stretches of the contact transient whose "
                                  "mean wrenches form the transient summary", ge=1)


@dataclass(frozen=True)
class EpisodeConfig:
    """Task definition: error model, limits and reward."""

    offset_range_m: float = key(0.010, "m", "estimation error drawn from U[-r, r]^2 "
                                "(paper: r = R)", ge=0)
    max_action_m: float = key(0.010, "m", "bound of each lateral correction component per step",
                              gt=0)
    max_probes: int = key(10, "count", "paper: at most 10 attempts", ge=1)
    divergence_limit_m: float = key(0.015, "m", "paper: fail beyond 15 mm; the commanded "
                                    "position from the taught pose (a slide: from the hole)",
                                    gt=0)
    insertion_depth_m: float = key(0.005, "m", "peg tip this far below the top surface = "
                                   "inserted", gt=0)
    probe_cost: float = key(0.01, "1", "reward subtracted per probe (insertion gives +1)")
    charge_unused_probes: bool = key(True, "bool", "a terminal failure (diverged, past the "
                                     "plate) also costs probe_cost for every probe left in "
                                     "max_probes, so giving up never pays better than trying")
    observe_correction: bool = key(False, "bool", "append accumulated correction (m) and probe "
                                   "index to the observation")
    observe_transient: bool = key(False, "bool", "append the probe's transient summary "
                                  "(transient_segments mean wrenches, N and N·m) to the "
                                  "observation")
    observe_pose: bool = key(False, "bool", "append the commanded and the measured flange "
                             "x, y, z at the probe's end (m, world frame) to the observation")
    tilt_action: bool = key(False, "bool", "append a wrist tilt (rx, ry; rad) to the action: "
                            "before descending, each probe turns the flange to it about the "
                            "nominal tip (the robot's tool point), (0, 0) = level; the "
                            "Cartesian wrist only")
    max_tilt_rad: float = key(0.05, "rad", "bound of each tilt component of the action "
                              "(tilt_action)", gt=0)


@dataclass(frozen=True)
class ApproachConfig:
    """How the wrist reaches the hover pose at reset (paper: a DMP learned from one demo)."""

    mode: str = key("dmp", "choice", '"dmp": follow the DMP from the start; '
                    '"hover": begin at rest there', one_of=APPROACH_MODES)
    demonstration: str = key("", "path", 'CSV/npz demonstration ("" = the one shipped with pih)')
    start_xyz_m: tuple[float, float, float] = key(
        (-0.10, 0.08, 0.15), "m", "flange start, world frame (above the hover pose)")
    start_jitter_m: float = key(0.0, "m", "start drawn uniformly within ± this on each axis",
                                ge=0)
    duration_s: float = key(0.0, "s", "DMP duration (0 = the demonstration's own)", ge=0)


@dataclass(frozen=True)
class VariationConfig:
    """Task variants drawn per episode at reset (all 0 = none drawn: the env's random stream
    is then what it is without this section). Each tilt or offset is drawn as a magnitude
    U[0, max] toward a direction U[0, 2π) and added, as a vector, to the fixed value in
    `geometry`; a range (lo, hi) with hi > 0 replaces the fixed value by a draw from it."""

    hole_tilt_max_rad: float = key(0.0, "rad", "hole axis tilt drawn up to this, direction "
                                   "uniform", ge=0)
    grasp_offset_max_m: float = key(0.0, "m", "re-grasp: peg axis offset drawn up to this, "
                                    "direction uniform", ge=0)
    grasp_tilt_max_rad: float = key(0.0, "rad", "re-grasp: peg axis tilt drawn up to this, "
                                    "direction uniform", ge=0)
    friction_range: tuple[float, float] = key((0.0, 0.0), "1", "friction drawn U[lo, hi] "
                                              "(hi = 0: geometry.friction)")
    rotational_stiffness_range_nm_per_rad: tuple[float, float] = key(
        (0.0, 0.0), "N·m/rad", "wrist rotational stiffness drawn log-uniformly in [lo, hi] "
        "(hi = 0: wrist.rotational_stiffness_nm_per_rad)")


@dataclass(frozen=True)
class PegInHoleConfig:
    """The whole resolved configuration."""

    geometry: GeometryConfig = field(default_factory=GeometryConfig)
    wrist: WristConfig = field(default_factory=WristConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    gac: GACConfig = field(default_factory=GACConfig)
    probe: ProbeConfig = field(default_factory=ProbeConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    approach: ApproachConfig = field(default_factory=ApproachConfig)
    variation: VariationConfig = field(default_factory=VariationConfig)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        for section in fields(self):
            values = dataclasses.asdict(getattr(self, section.name))
            out[section.name] = {k: list(v) if isinstance(v, tuple) else v
                                 for k, v in values.items()}
        return out

    def config_hash(self) -> str:
        """Stable short hash of what shapes a probe's wrench (everything but the sensor
        noise/filter and the approach path), used to refuse a model trained for another
        geometry."""
        payload = self.to_dict()
        payload.pop("sensor")
        payload.pop("approach")
        payload["episode"].pop("observe_pose")  # what the robot reads, not how it probes
        for name in ("tilt_action", "max_tilt_rad"):  # what it may do: a level probe is the same
            payload["episode"].pop(name)
        # Keys added after models were first trained count only when set away from their
        # defaults, so a configuration that does not use them keeps the hash it had before
        # they existed (trained models stay valid).
        defaults = PegInHoleConfig().to_dict()
        for section, name in VARIANT_KEYS + LATER_KEYS:
            if section in payload and payload[section][name] == defaults[section][name]:
                del payload[section][name]
        if not payload["variation"]:
            payload.pop("variation")
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]

    def replace(self, **overrides: Any) -> PegInHoleConfig:
        """Return a copy with `section__key=value` or `key=value` overrides applied."""
        return build_config(self.to_dict(), **overrides)


_SECTION_TYPES = {
    "geometry": GeometryConfig, "wrist": WristConfig, "contact": ContactConfig,
    "sensor": SensorConfig, "gac": GACConfig, "probe": ProbeConfig, "episode": EpisodeConfig,
    "approach": ApproachConfig, "variation": VariationConfig,
}


# Keys of the task variants (issue 11): off at their defaults; see `config_hash`.
VARIANT_KEYS = (
    [("geometry", k) for k in ("hole_tilt_rad", "hole_tilt_direction_rad", "grasp_offset_m",
                               "grasp_tilt_rad", "grasp_tilt_direction_rad")]
    + [("wrist", "pose_repeatability_m")]
    + [("variation", f.name) for f in fields(VariationConfig)])

# The `wrist` keys of what carries the peg (issue 22): off (the Cartesian wrist) at their
# defaults; a recipe trains on the robot it will run on (`at_cad_geometry`).
EMBODIMENT_KEYS = ("embodiment", "arm_base_xyz_m")

# Keys of the probe stop rules, the transient observation (issue 14), the contact model
# (issue 10) and the reward's charge for giving up (issue 13): neutral for the physics at their
# defaults, which reproduce the converged probe on the reference contact; and the embodiment
# (issue 22), whose default is the Cartesian wrist; see `config_hash`.
LATER_KEYS = ([("probe", k) for k in ("stop_rule", "contact_time_s", "contact_window_s",
                                      "transient_segments")]
              + [("episode", "observe_transient"), ("episode", "charge_unused_probes")]
              + [("contact", "model")]
              + [("wrist", k) for k in EMBODIMENT_KEYS])

# Named presets (`build_config("tilted")`): YAML files shipped inside the package (package
# data), found by name from any directory; the repository has no copies or links of them.
PRESETS_DIR = Path(__file__).resolve().parent / "presets"


def preset_names() -> list[str]:
    """Names of the packaged presets, e.g. "tilted" for peg_env/presets/tilted.yaml."""
    return sorted(path.stem for path in PRESETS_DIR.glob("*.yaml"))


def resolve_config_path(name_or_path: str | Path) -> Path:
    """A YAML path as given, or, for a bare name (no path separator, no .yaml/.yml suffix)
    that is not an existing file, the packaged preset of that name."""
    path = Path(name_or_path)
    text = str(name_or_path)
    is_name = (isinstance(name_or_path, str) and "/" not in text and "\\" not in text
               and path.suffix not in (".yaml", ".yml") and not path.exists())
    if not is_name:
        return path
    preset = PRESETS_DIR / f"{text}.yaml"
    if not preset.is_file():
        raise ConfigError(f"unknown config preset {text!r}; expected a YAML file path or one "
                          f"of the presets {preset_names()}")
    return preset


def _key_index() -> dict[str, str]:
    """Map each unique key name to its section, so single keys can be overridden by name."""
    index: dict[str, str] = {}
    for section, cls in _SECTION_TYPES.items():
        for f in fields(cls):
            if f.name in index:
                raise RuntimeError(f"config key {f.name} is not unique across sections")
            index[f.name] = section
    return index


KEY_TO_SECTION = _key_index()


def load_yaml(path: str | Path) -> dict[str, Any]:
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
    except FileNotFoundError as exc:
        raise ConfigError(f"config file not found: {path}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"config file {path} is not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a mapping of sections")
    return data


def _coerce(section: str, cls: type, field_name: str, value: Any) -> Any:
    default = {f.name: f for f in fields(cls)}[field_name].default
    name = f"{section}.{field_name}"
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{name} must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if (isinstance(value, bool) or not isinstance(value, int | float)
                or not math.isfinite(value) or int(value) != value):
            raise ConfigError(f"{name} must be an integer, got {value!r}")
        return int(value)
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{name} must be finite, got {value!r}")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{name} must be a string, got {value!r}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, list | tuple) or len(value) != len(default):
            raise ConfigError(f"{name} must be a list of {len(default)} numbers, got {value!r}")
        items = tuple(_coerce_number(name, v) for v in value)
        return items
    return value


def _coerce_number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{name} must hold finite numbers, got {value!r}")
    return float(value)


def build_config(base: dict[str, Any] | str | Path | PegInHoleConfig | None = None,
                 **overrides: Any) -> PegInHoleConfig:
    """Resolve a configuration from defaults, a YAML path or nested dict, and overrides.

    `base` may also name a packaged preset (``"tilted"``; see `resolve_config_path`).
    Overrides may name a key alone (``gamma=0.4``) when the name is unique, or with its section
    (``gac__gamma=0.4``). Unknown sections or keys raise `ConfigError` naming them.
    """
    if isinstance(base, PegInHoleConfig):
        nested: dict[str, Any] = base.to_dict()
    elif isinstance(base, str | Path):
        nested = load_yaml(resolve_config_path(base))
    elif base is None:
        nested = {}
    elif isinstance(base, dict):
        nested = {k: dict(v) if isinstance(v, dict) else v for k, v in base.items()}
    else:
        raise ConfigError(f"config must be a path, dict or PegInHoleConfig, got {type(base)}")
    for override, value in overrides.items():
        if "__" in override:
            section, name = override.split("__", 1)
        elif override in KEY_TO_SECTION:
            section, name = KEY_TO_SECTION[override], override
        else:
            raise ConfigError(f"unknown config key {override!r}")
        nested.setdefault(section, {})
        if not isinstance(nested[section], dict):
            raise ConfigError(f"config section {section!r} must be a mapping")
        nested[section][name] = value
    sections: dict[str, Any] = {}
    for section, values in nested.items():
        if section not in _SECTION_TYPES:
            raise ConfigError(f"unknown config section {section!r}; "
                              f"expected one of {sorted(_SECTION_TYPES)}")
        cls = _SECTION_TYPES[section]
        if values is None:
            values = {}
        if not isinstance(values, dict):
            raise ConfigError(f"config section {section!r} must be a mapping")
        known = {f.name for f in fields(cls)}
        for name in values:
            if name not in known:
                raise ConfigError(f"unknown config key {section}.{name}; "
                                  f"expected one of {sorted(known)}")
        sections[section] = cls(**{k: _coerce(section, cls, k, v) for k, v in values.items()})
    config = PegInHoleConfig(**sections)
    validate(config)
    return config


# The geometry a robot knows from CAD (radii, clearance, lengths, chamfer, the bore's wedges),
# as opposed to the errors a variant fixes or draws (tilts, grasp) and a material's friction.
CAD_GEOMETRY_KEYS = ("peg_radius_m", "radial_clearance_m", "peg_length_m", "peg_mass_kg",
                     "hole_depth_m", "chamfer_m", "ring_segments", "surface_outer_radius_m")


def at_cad_geometry(base: PegInHoleConfig, part: PegInHoleConfig) -> PegInHoleConfig:
    """`base` with `part`'s CAD geometry (`CAD_GEOMETRY_KEYS`) and robot (`EMBODIMENT_KEYS`)
    and none of `part`'s errors: how a recipe trains for a part it knows from its drawing
    (issue 20), on the arm or wrist that will insert it."""
    values, part_values = base.to_dict(), part.to_dict()
    values["geometry"] = {**values["geometry"],
                          **{k: part_values["geometry"][k] for k in CAD_GEOMETRY_KEYS}}
    values["wrist"] = {**values["wrist"],
                       **{k: part_values["wrist"][k] for k in EMBODIMENT_KEYS}}
    return build_config(values)


def _require(condition: bool, name: str, value: Any, allowed: str) -> None:
    if not condition:
        raise ConfigError(f"{name} = {value!r} is invalid: must be {allowed}")


def _describe(check: dict[str, Any]) -> str:
    """A field's constraints as the text after "must be", e.g. ">= 8 and a multiple of 4"."""
    return " and ".join(_CONSTRAINTS[name][1](arg) for name, arg in check.items())


def validate(c: PegInHoleConfig) -> None:
    """Refuse physically impossible or numerically unsafe settings, naming the key: first each
    field's own constraints (from its metadata), then the relations between fields."""
    for section, cls in _SECTION_TYPES.items():
        for f in fields(cls):
            check = f.metadata["check"]
            value = getattr(getattr(c, section), f.name)
            _require(all(_CONSTRAINTS[name][0](value, arg) for name, arg in check.items()),
                     f"{section}.{f.name}", value, _describe(check))
    _check_relations(c)


def _check_relations(c: PegInHoleConfig) -> None:
    """Checks that involve more than one key, or the elements of a tuple-valued key."""
    g, w, ct, s, p, e, a = c.geometry, c.wrist, c.contact, c.sensor, c.probe, c.episode, c.approach
    _require(p.contact_window_s <= p.contact_time_s, "probe.contact_window_s",
             p.contact_window_s, f"<= probe.contact_time_s ({p.contact_time_s})")
    _require(p.contact_time_s < p.timeout_s, "probe.contact_time_s", p.contact_time_s,
             f"< probe.timeout_s ({p.timeout_s})")
    _require(g.hole_depth_m >= e.insertion_depth_m, "geometry.hole_depth_m", g.hole_depth_m,
             f">= episode.insertion_depth_m ({e.insertion_depth_m})")
    _require(g.chamfer_m < 0.5 * g.hole_depth_m, "geometry.chamfer_m", g.chamfer_m,
             "in [0, hole_depth_m / 2)")
    _require(g.surface_outer_radius_m > g.hole_radius_m + g.chamfer_m + 0.002,
             "geometry.surface_outer_radius_m", g.surface_outer_radius_m,
             "at least 2 mm beyond the hole radius plus chamfer")
    _require(g.peg_length_m > e.insertion_depth_m, "geometry.peg_length_m", g.peg_length_m,
             "> episode.insertion_depth_m")
    for axis, k in zip("xyz", w.stiffness_n_per_m, strict=True):
        _require(k > 0, f"wrist.stiffness_n_per_m[{axis}]", k, "> 0")
    _require(ct.solref_timeconst_s >= 2 * w.timestep_s, "contact.solref_timeconst_s",
             ct.solref_timeconst_s, f">= 2 physics timesteps ({2 * w.timestep_s:.2e} s)")
    dmin, dmax, width = ct.solimp
    _require(0 < dmin <= dmax < 1 and width > 0, "contact.solimp", ct.solimp,
             "0 < dmin <= dmax < 1 and width > 0")
    _require(ct.model == "reference" or g.chamfer_m == 0, "contact.model", ct.model,
             "'reference' with a chamfer (the fast model's spokes and bore boxes have none)")
    _require(s.lowpass_cutoff_hz < 0.5 * w.control_rate_hz, "sensor.lowpass_cutoff_hz",
             s.lowpass_cutoff_hz, "in [0, control_rate_hz / 2) (0 disables the filter)")
    _require(s.sample_rate_hz <= w.control_rate_hz, "sensor.sample_rate_hz", s.sample_rate_hz,
             f"<= wrist.control_rate_hz ({w.control_rate_hz}): a faster sensor gives a fresh "
             "sample every tick, which is 0")
    _require(s.sample_rate_hz == 0 or s.lowpass_cutoff_hz < 0.5 * s.sample_rate_hz,
             "sensor.lowpass_cutoff_hz", s.lowpass_cutoff_hz,
             "below half of sensor.sample_rate_hz (the filter runs on the sensor's samples)")
    _require(p.convergence_window_s >= 5 * w.control_dt_s, "probe.convergence_window_s",
             p.convergence_window_s, "at least 5 control ticks")
    _require(p.timeout_s > p.convergence_window_s, "probe.timeout_s", p.timeout_s,
             "> probe.convergence_window_s")
    _require(a.start_xyz_m[2] > g.peg_length_m + p.hover_height_m, "approach.start_xyz_m",
             a.start_xyz_m, "above the hover pose (z > peg_length_m + hover_height_m)")
    _require(a.start_jitter_m < 0.5 * (a.start_xyz_m[2] - g.peg_length_m),
             "approach.start_jitter_m", a.start_jitter_m, "in [0, half the start height)")
    _require(not e.tilt_action or w.embodiment == "cartesian", "episode.tilt_action",
             e.tilt_action, "false with wrist.embodiment 'panda' (the arm's tilt is not "
             "implemented)")
    _check_variants(c)


def min_ring_segments(hole_radius_m: float, radial_clearance_m: float) -> int:
    """Fewest wedges (a multiple of 4, >= 8) whose polygon's corner error
    r (1/cos(π/N) - 1) (`scene.polygon_radius_error_m`) is below a quarter of the clearance."""
    n = math.pi / math.acos(1.0 / (1.0 + 0.25 * radial_clearance_m / hole_radius_m))
    return max(8, 4 * (math.floor(n / 4) + 1))


def _check_variants(c: PegInHoleConfig) -> None:
    """Checks of the task-variant keys: the bore polygon against the clearance, the hover pose
    against the tilts, the grasp within the peg, and the draw ranges."""
    g, p, e, v = c.geometry, c.probe, c.episode, c.variation
    corner_m = g.hole_radius_m * (1.0 / math.cos(math.pi / g.ring_segments) - 1.0)
    _require(corner_m < 0.25 * g.radial_clearance_m, "geometry.ring_segments", g.ring_segments,
             f"at least {min_ring_segments(g.hole_radius_m, g.radial_clearance_m)}: the bore "
             f"polygon's corner error r(1/cos(π/N)-1) = {corner_m * 1e6:.1f} µm must stay below "
             f"a quarter of radial_clearance_m ({0.25 * g.radial_clearance_m * 1e6:.1f} µm)")
    hole_tilt = g.hole_tilt_rad + v.hole_tilt_max_rad
    grasp_tilt = g.grasp_tilt_rad + v.grasp_tilt_max_rad
    _require(hole_tilt < 0.25 and grasp_tilt < 0.25, "geometry.hole_tilt_rad/grasp_tilt_rad",
             (hole_tilt, grasp_tilt), "below 0.25 rad each, fixed plus variation maximum")
    drop_m = ((e.divergence_limit_m + g.peg_radius_m) * math.tan(hole_tilt)
              + g.peg_radius_m * math.sin(grasp_tilt))
    _require(p.hover_height_m > drop_m, "probe.hover_height_m", p.hover_height_m,
             f"above the tilted plate's rise within divergence_limit_m plus the tilted peg's "
             f"edge drop ({drop_m:.4g} m), so that the hover pose is out of contact")
    grasp_m = math.hypot(*g.grasp_offset_m) + v.grasp_offset_max_m
    _require(grasp_m < g.peg_radius_m, "geometry.grasp_offset_m", g.grasp_offset_m,
             f"within the peg: |offset| + variation.grasp_offset_max_m < peg_radius_m "
             f"({g.peg_radius_m})")
    lo, hi = v.friction_range
    _require(0 <= lo <= hi, "variation.friction_range", v.friction_range,
             "0 <= lo <= hi ((0, 0) = use geometry.friction)")
    lo, hi = v.rotational_stiffness_range_nm_per_rad
    _require((lo, hi) == (0, 0) or 0 < lo <= hi, "variation.rotational_stiffness_range_nm_per_rad",
             v.rotational_stiffness_range_nm_per_rad,
             "0 < lo <= hi, or (0, 0) = use wrist.rotational_stiffness_nm_per_rad")


def units_table(config: PegInHoleConfig) -> list[tuple[str, Any, str]]:
    """(key, value, comment) rows; the comment is "[unit] doc", plus the key's own range
    constraint when it has one, all read from the field metadata."""
    rows: list[tuple[str, Any, str]] = []
    for section, cls in _SECTION_TYPES.items():
        for f in fields(cls):
            meta = f.metadata
            comment = f"[{meta['unit']}] {meta['doc']}"
            if meta["check"]:
                comment += f"; {_describe(meta['check'])}"
            rows.append((f"{section}.{f.name}", getattr(getattr(config, section), f.name),
                         comment))
    return rows


def to_commented_yaml(config: PegInHoleConfig) -> str:
    """The configuration as YAML with each key's unit and meaning in a comment (what
    `pih config` prints; `configs/paper.yaml` is `DEFAULTS_YAML_HEADER` plus this of the
    defaults)."""
    lines = ["# pih configuration, SI units (m, N, N·m, s); each key's comment: [unit] meaning."]
    current = ""
    for key_name, value, comment in units_table(config):
        section, name = key_name.split(".", 1)
        if section != current:
            lines.append(f"{section}:")
            current = section
        text = yaml.safe_dump(list(value) if isinstance(value, tuple) else value,
                              default_flow_style=True).strip()
        text = text.removesuffix("...").strip()
        lines.append(f"  {name}: {text}  # {comment}")
    return "\n".join(lines) + "\n"


DEFAULTS_YAML_HEADER = """\
# configs/paper.yaml: a commented dump of pih's built-in defaults, the paper's parameters.
# The defaults are the dataclasses in peg_env/config.py; pih reads this file only when it is
# passed as --config. tests/test_config.py keeps it equal to the dump; regenerate it with
#   python -c "from peg_env.config import dump_defaults; dump_defaults('configs/paper.yaml')"
"""


def dump_defaults(path: str | Path | None = None) -> str:
    """`DEFAULTS_YAML_HEADER` plus the commented YAML of the defaults (`configs/paper.yaml`),
    written to `path` when given."""
    text = DEFAULTS_YAML_HEADER + to_commented_yaml(build_config())
    if path is not None:
        Path(path).write_text(text, encoding="utf-8")
    return text
