"""Typed, validated configuration of the peg-in-hole simulation (SI units throughout).

The defaults are the paper's parameters (Jha et al., "Experiment Details"); `configs/paper.yaml`
mirrors them key for key with the unit of each key in a comment. One `PegInHoleConfig` is built
at the edge (from YAML, a dict and keyword overrides), validated once with messages that name the
key, and then passed around as a typed object.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml


class ConfigError(ValueError):
    """An impossible or malformed configuration; the message names the offending key."""


@dataclass(frozen=True)
class GeometryConfig:
    """Peg and hole shapes. The hole is a ring of box walls over a floor (MuJoCo collides convex
    hulls only, so a concave bore has to be assembled from convex pieces)."""

    peg_radius_m: float = 0.010  # m, paper: 20 mm peg
    radial_clearance_m: float = 0.001  # m, hole radius minus peg radius (paper: 22 mm hole)
    peg_length_m: float = 0.050  # m, peg length below the F/T sensor site
    peg_mass_kg: float = 0.10  # kg, peg mass (weight tared away by the sensor)
    hole_depth_m: float = 0.025  # m, from the top surface to the hole floor
    chamfer_m: float = 0.0  # m, 45-degree chamfer leg on the hole's rim (0 = sharp edge)
    ring_segments: int = 48  # count, convex wall wedges around the bore (multiple of 4)
    surface_outer_radius_m: float = 0.045  # m, outer radius of the flat top surface
    friction: float = 0.3  # 1, Coulomb sliding friction coefficient peg/hole

    @property
    def hole_radius_m(self) -> float:
        return self.peg_radius_m + self.radial_clearance_m


@dataclass(frozen=True)
class WristConfig:
    """Cartesian compliant wrist standing in for the industrial arm's stiffness controller."""

    stiffness_n_per_m: tuple[float, float, float] = (10000.0, 10000.0, 2000.0)  # N/m, Kx Ky Kz
    rotational_stiffness_nm_per_rad: float = 20000.0  # N·m/rad, each axis; stiff vs contact
    damping_ratio: float = 1.0  # 1, of each translational and rotational axis (1 = critical)
    flange_mass_kg: float = 0.5  # kg, apparent mass of the arm at the flange
    rotational_armature_kg_m2: float = 1.0e-2  # kg·m², apparent rotational inertia of the arm
    control_rate_hz: float = 280.0  # Hz, paper: the robot's default control rate
    substeps: int = 4  # count, physics steps per control tick (timestep = 1/(rate*substeps))

    @property
    def control_dt_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def timestep_s(self) -> float:
        return 1.0 / (self.control_rate_hz * self.substeps)


@dataclass(frozen=True)
class ContactConfig:
    """MuJoCo contact model parameters, chosen by measurement (see tests/test_physics.py)."""

    solref_timeconst_s: float = 0.002  # s, contact spring time constant (>= 2 timesteps)
    solref_dampratio: float = 1.0  # 1, contact damping ratio
    solimp: tuple[float, float, float] = (0.95, 0.99, 0.0005)  # 1, 1, m: dmin, dmax, width
    impratio: float = 1.0  # 1, frictional-to-normal impedance ratio (elliptic cones)
    margin_m: float = 0.0  # m, contact detection margin
    ccd_tolerance: float = 1e-10  # m, convex collider tolerance (1e-6 gave bogus deep contacts)
    ccd_iterations: int = 200  # count, convex collider iteration cap
    model: str = "reference"  # -, contact geometry: "reference" (wedge meshes) or "fast" (spokes)


@dataclass(frozen=True)
class SensorConfig:
    """Wrist force/torque sensor. Noise is drawn from the env's RNG (MuJoCo's own sensor `noise`
    attribute is not applied by the simulator)."""

    force_noise_std_n: float = 0.0  # N, Gaussian noise per force component
    torque_noise_std_nm: float = 0.0  # N·m, Gaussian noise per torque component
    lowpass_cutoff_hz: float = 0.0  # Hz, first-order low-pass cutoff (0 = no filter)


@dataclass(frozen=True)
class GACConfig:
    """Generalized accommodation controller, paper Eq. (1); steady force f = v(1-γ)/K_a."""

    approach_speed_m_per_s: float = 0.020  # m/s, reference velocity v along the approach axis
    gamma: float = 0.5  # 1, discount of the force integral, in (0, 1)
    accommodation_gain_m_per_n_s: float = 2.0e-3  # m/(N·s), K_a on the approach axis
    all_axes: bool = False  # GAC on x, y, z instead of z only (rotation stays stiff)


@dataclass(frozen=True)
class ProbeConfig:
    """One quasi-static contact probe: GAC descent until the wrench settles or the peg inserts."""

    hover_height_m: float = 0.002  # m, peg tip above the top surface at the probe start
    convergence_window_s: float = 0.15  # s, window of the quasi-steady test and wrench mean
    force_tolerance_n: float = 0.01  # N, max drift of each force's half-window mean
    torque_tolerance_nm: float = 0.0002  # N·m, max drift of each moment's half-window mean
    min_contact_force_n: float = 0.5  # N, |Fz| needed before a probe can count as converged
    settle_time_constants: float = 5.0  # 1, GAC time constants in contact before convergence
    timeout_s: float = 30.0  # s, time cap of one probe (the paper recorded 30 s)
    move_speed_m_per_s: float = 0.05  # m/s, speed of retract and lateral repositioning moves
    settle_time_s: float = 0.05  # s, dwell after a repositioning move before probing


@dataclass(frozen=True)
class EpisodeConfig:
    """Task definition: error model, limits and reward."""

    offset_range_m: float = 0.010  # m, estimation error drawn from U[-r, r]^2 (paper: r = R)
    max_action_m: float = 0.010  # m, bound of each lateral correction component per step
    max_probes: int = 10  # count, paper: at most 10 attempts
    divergence_limit_m: float = 0.015  # m, paper: fail beyond 15 mm from the true hole
    insertion_depth_m: float = 0.005  # m, peg tip this far below the top surface = inserted
    probe_cost: float = 0.01  # 1, reward subtracted per probe (insertion gives +1)
    observe_correction: bool = False  # append accumulated correction (m) and probe index


@dataclass(frozen=True)
class ApproachConfig:
    """How the wrist reaches the hover pose at reset (paper: a DMP learned from one demo)."""

    mode: str = "dmp"  # -, "dmp": follow the DMP from the start; "hover": begin at rest there
    demonstration: str = ""  # path, CSV/npz demonstration ("" = the one shipped with pih)
    start_xyz_m: tuple[float, float, float] = (-0.10, 0.08, 0.15)  # m, flange start, world
    start_jitter_m: float = 0.0  # m, start drawn uniformly within ± this on each axis
    duration_s: float = 0.0  # s, DMP duration (0 = the demonstration's own)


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
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]

    def replace(self, **overrides: Any) -> PegInHoleConfig:
        """Return a copy with `section__key=value` or `key=value` overrides applied."""
        return build_config(self.to_dict(), **overrides)


_SECTION_TYPES = {
    "geometry": GeometryConfig, "wrist": WristConfig, "contact": ContactConfig,
    "sensor": SensorConfig, "gac": GACConfig, "probe": ProbeConfig, "episode": EpisodeConfig,
    "approach": ApproachConfig,
}
APPROACH_MODES = ("dmp", "hover")
CONTACT_MODELS = ("reference", "fast")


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


def _coerce(section: str, cls: type, key: str, value: Any) -> Any:
    ftype = {f.name: f for f in fields(cls)}[key]
    default = ftype.default
    name = f"{section}.{key}"
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{name} must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int | float) or int(value) != value:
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

    Overrides may name a key alone (``gamma=0.4``) when the name is unique, or with its section
    (``gac__gamma=0.4``). Unknown sections or keys raise `ConfigError` naming them.
    """
    if isinstance(base, PegInHoleConfig):
        nested: dict[str, Any] = base.to_dict()
    elif isinstance(base, str | Path):
        nested = load_yaml(base)
    elif base is None:
        nested = {}
    elif isinstance(base, dict):
        nested = {k: dict(v) if isinstance(v, dict) else v for k, v in base.items()}
    else:
        raise ConfigError(f"config must be a path, dict or PegInHoleConfig, got {type(base)}")
    for key, value in overrides.items():
        if "__" in key:
            section, name = key.split("__", 1)
        elif key in KEY_TO_SECTION:
            section, name = KEY_TO_SECTION[key], key
        else:
            raise ConfigError(f"unknown config key {key!r}")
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
        for key in values:
            if key not in known:
                raise ConfigError(f"unknown config key {section}.{key}; "
                                  f"expected one of {sorted(known)}")
        sections[section] = cls(**{k: _coerce(section, cls, k, v) for k, v in values.items()})
    config = PegInHoleConfig(**sections)
    validate(config)
    return config


def _require(condition: bool, key: str, value: Any, allowed: str) -> None:
    if not condition:
        raise ConfigError(f"{key} = {value!r} is invalid: must be {allowed}")


def validate(c: PegInHoleConfig) -> None:
    """Refuse physically impossible or numerically unsafe settings, naming the key."""
    g, w, ct, s, gac, p, e = c.geometry, c.wrist, c.contact, c.sensor, c.gac, c.probe, c.episode
    a = c.approach
    _require(g.peg_radius_m > 0, "geometry.peg_radius_m", g.peg_radius_m, "> 0")
    _require(g.radial_clearance_m > 0, "geometry.radial_clearance_m", g.radial_clearance_m,
             "> 0 (a peg wider than or equal to the hole cannot be inserted)")
    _require(g.peg_length_m > 0, "geometry.peg_length_m", g.peg_length_m, "> 0")
    _require(g.peg_mass_kg > 0, "geometry.peg_mass_kg", g.peg_mass_kg, "> 0")
    _require(g.hole_depth_m >= e.insertion_depth_m, "geometry.hole_depth_m", g.hole_depth_m,
             f">= episode.insertion_depth_m ({e.insertion_depth_m})")
    _require(0 <= g.chamfer_m < 0.5 * g.hole_depth_m, "geometry.chamfer_m", g.chamfer_m,
             "in [0, hole_depth_m / 2)")
    _require(g.ring_segments >= 8 and g.ring_segments % 4 == 0, "geometry.ring_segments",
             g.ring_segments, "a multiple of 4, at least 8")
    _require(g.surface_outer_radius_m > g.hole_radius_m + g.chamfer_m + 0.002,
             "geometry.surface_outer_radius_m", g.surface_outer_radius_m,
             "at least 2 mm beyond the hole radius plus chamfer")
    _require(g.friction >= 0, "geometry.friction", g.friction, ">= 0")
    for axis, k in zip("xyz", w.stiffness_n_per_m, strict=True):
        _require(k > 0, f"wrist.stiffness_n_per_m[{axis}]", k, "> 0")
    _require(w.rotational_stiffness_nm_per_rad > 0, "wrist.rotational_stiffness_nm_per_rad",
             w.rotational_stiffness_nm_per_rad, "> 0")
    _require(w.damping_ratio > 0, "wrist.damping_ratio", w.damping_ratio, "> 0")
    _require(w.flange_mass_kg > 0, "wrist.flange_mass_kg", w.flange_mass_kg, "> 0")
    _require(w.rotational_armature_kg_m2 >= 0, "wrist.rotational_armature_kg_m2",
             w.rotational_armature_kg_m2, ">= 0")
    _require(w.control_rate_hz > 0, "wrist.control_rate_hz", w.control_rate_hz, "> 0")
    _require(w.substeps >= 1, "wrist.substeps", w.substeps, ">= 1")
    _require(ct.solref_timeconst_s >= 2 * w.timestep_s, "contact.solref_timeconst_s",
             ct.solref_timeconst_s, f">= 2 physics timesteps ({2 * w.timestep_s:.2e} s)")
    _require(ct.solref_dampratio > 0, "contact.solref_dampratio", ct.solref_dampratio, "> 0")
    dmin, dmax, width = ct.solimp
    _require(0 < dmin <= dmax < 1 and width > 0, "contact.solimp", ct.solimp,
             "0 < dmin <= dmax < 1 and width > 0")
    _require(ct.impratio >= 1, "contact.impratio", ct.impratio, ">= 1")
    _require(ct.margin_m >= 0, "contact.margin_m", ct.margin_m, ">= 0")
    _require(ct.ccd_tolerance > 0, "contact.ccd_tolerance", ct.ccd_tolerance, "> 0")
    _require(ct.ccd_iterations >= 1, "contact.ccd_iterations", ct.ccd_iterations, ">= 1")
    _require(ct.model in CONTACT_MODELS, "contact.model", ct.model, f"one of {CONTACT_MODELS}")
    _require(s.force_noise_std_n >= 0, "sensor.force_noise_std_n", s.force_noise_std_n, ">= 0")
    _require(s.torque_noise_std_nm >= 0, "sensor.torque_noise_std_nm", s.torque_noise_std_nm,
             ">= 0")
    _require(0 <= s.lowpass_cutoff_hz < 0.5 * w.control_rate_hz, "sensor.lowpass_cutoff_hz",
             s.lowpass_cutoff_hz, "in [0, control_rate_hz / 2) (0 disables the filter)")
    _require(gac.approach_speed_m_per_s > 0, "gac.approach_speed_m_per_s",
             gac.approach_speed_m_per_s, "> 0")
    _require(0 < gac.gamma < 1, "gac.gamma", gac.gamma, "in the open interval (0, 1)")
    _require(gac.accommodation_gain_m_per_n_s > 0, "gac.accommodation_gain_m_per_n_s",
             gac.accommodation_gain_m_per_n_s, "> 0")
    _require(p.hover_height_m > 0, "probe.hover_height_m", p.hover_height_m, "> 0")
    _require(p.convergence_window_s >= 5 * w.control_dt_s, "probe.convergence_window_s",
             p.convergence_window_s, "at least 5 control ticks")
    _require(p.force_tolerance_n > 0, "probe.force_tolerance_n", p.force_tolerance_n, "> 0")
    _require(p.torque_tolerance_nm > 0, "probe.torque_tolerance_nm", p.torque_tolerance_nm, "> 0")
    _require(p.min_contact_force_n > 0, "probe.min_contact_force_n", p.min_contact_force_n, "> 0")
    _require(p.settle_time_constants >= 0, "probe.settle_time_constants",
             p.settle_time_constants, ">= 0")
    _require(p.timeout_s > p.convergence_window_s, "probe.timeout_s", p.timeout_s,
             "> probe.convergence_window_s")
    _require(p.move_speed_m_per_s > 0, "probe.move_speed_m_per_s", p.move_speed_m_per_s, "> 0")
    _require(p.settle_time_s >= 0, "probe.settle_time_s", p.settle_time_s, ">= 0")
    _require(e.offset_range_m >= 0, "episode.offset_range_m", e.offset_range_m, ">= 0")
    _require(e.max_action_m > 0, "episode.max_action_m", e.max_action_m, "> 0")
    _require(e.max_probes >= 1, "episode.max_probes", e.max_probes, ">= 1")
    _require(e.divergence_limit_m > 0, "episode.divergence_limit_m", e.divergence_limit_m, "> 0")
    _require(e.insertion_depth_m > 0, "episode.insertion_depth_m", e.insertion_depth_m, "> 0")
    _require(g.peg_length_m > e.insertion_depth_m, "geometry.peg_length_m", g.peg_length_m,
             "> episode.insertion_depth_m")
    _require(a.mode in APPROACH_MODES, "approach.mode", a.mode, f"one of {APPROACH_MODES}")
    _require(a.start_xyz_m[2] > g.peg_length_m + p.hover_height_m, "approach.start_xyz_m",
             a.start_xyz_m, "above the hover pose (z > peg_length_m + hover_height_m)")
    _require(0 <= a.start_jitter_m < 0.5 * (a.start_xyz_m[2] - g.peg_length_m),
             "approach.start_jitter_m", a.start_jitter_m, "in [0, half the start height)")
    _require(a.duration_s >= 0, "approach.duration_s", a.duration_s,
             ">= 0 (0 = the demonstration's)")


def units_table(config: PegInHoleConfig) -> list[tuple[str, Any, str]]:
    """(key, value, comment-with-unit) rows, read from the dataclass source comments."""
    import inspect

    rows: list[tuple[str, Any, str]] = []
    for section, cls in _SECTION_TYPES.items():
        comments: dict[str, str] = {}
        for line in inspect.getsource(cls).splitlines():
            stripped = line.strip()
            if ":" in stripped and "#" in stripped and not stripped.startswith(("#", '"')):
                name = stripped.split(":", 1)[0].strip()
                comments[name] = stripped.split("#", 1)[1].strip()
        for f in fields(cls):
            rows.append((f"{section}.{f.name}", getattr(getattr(config, section), f.name),
                         comments.get(f.name, "")))
    return rows


def to_commented_yaml(config: PegInHoleConfig) -> str:
    """The configuration as YAML with each key's unit comment (what `pih config` prints and
    what `configs/paper.yaml` was written from)."""
    lines = ["# pih configuration: SI units; each key's comment gives its unit and meaning."]
    current = ""
    for key, value, comment in units_table(config):
        section, name = key.split(".", 1)
        if section != current:
            lines.append(f"{section}:")
            current = section
        text = yaml.safe_dump(list(value) if isinstance(value, tuple) else value,
                              default_flow_style=True).strip()
        text = text.removesuffix("...").strip()
        lines.append(f"  {name}: {text}  # {comment}")
    return "\n".join(lines) + "\n"
