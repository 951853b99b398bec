"""Configuration: the dataclasses are the defaults (configs/paper.yaml is their dump), each key
carries its unit, doc and range in its metadata, and validation names the offending key."""

from __future__ import annotations

import re
from dataclasses import fields
from pathlib import Path
from typing import Any

import pytest

from peg_env.config import (
    _CONSTRAINTS,
    _SECTION_TYPES,
    DEFAULTS_YAML_HEADER,
    ConfigError,
    PegInHoleConfig,
    build_config,
    dump_defaults,
    key,
    to_commented_yaml,
    units_table,
)

PAPER_YAML = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"
DEFAULT_CONFIG_HASH = "c34eda0f3e371f6e"  # issue 21: the 5 µm contact margin; see below
SI_UNITS = {"m", "N", "N·m", "s", "kg", "Hz", "N/m", "N·m/rad", "kg·m²", "m/s", "m/(N·s)",
            "1", "1, 1, m", "count", "bool", "path", "choice", "rad", "N/√s", "N·m/√s"}
ALL_FIELDS = [(section, f) for section, cls in _SECTION_TYPES.items() for f in fields(cls)]


def test_default_config_hash_is_pinned() -> None:
    """The defaults must not drift silently: a changed value changes the hash that trained models
    are checked against. Update DEFAULT_CONFIG_HASH only for a deliberate change of defaults."""
    assert build_config() == PegInHoleConfig()
    assert build_config().config_hash() == DEFAULT_CONFIG_HASH


def test_paper_yaml_loads_to_exactly_the_defaults() -> None:
    assert build_config(PAPER_YAML) == build_config() == PegInHoleConfig()
    assert build_config(PAPER_YAML).to_dict() == PegInHoleConfig().to_dict()


def test_paper_yaml_is_the_dump_of_the_defaults() -> None:
    text = PAPER_YAML.read_text(encoding="utf-8")
    assert text == DEFAULTS_YAML_HEADER + to_commented_yaml(build_config()), (
        "configs/paper.yaml is out of date; regenerate it with python -c \"from peg_env.config "
        "import dump_defaults; dump_defaults('configs/paper.yaml')\"")
    assert dump_defaults() == text


def test_paper_numbers() -> None:
    c = PegInHoleConfig()
    assert c.geometry.peg_radius_m * 2 == pytest.approx(0.020)
    assert c.geometry.hole_radius_m * 2 == pytest.approx(0.022)
    assert c.wrist.stiffness_n_per_m == (10000.0, 10000.0, 2000.0)
    assert c.wrist.control_rate_hz == 280.0
    assert c.episode.max_probes == 10 and c.episode.divergence_limit_m == pytest.approx(0.015)
    assert c.episode.offset_range_m == pytest.approx(c.geometry.peg_radius_m)


@pytest.mark.parametrize(("section", "f"), ALL_FIELDS,
                         ids=[f"{s}.{f.name}" for s, f in ALL_FIELDS])
def test_every_key_has_unit_doc_and_known_constraints(section: str, f: Any) -> None:
    meta = f.metadata
    assert meta["unit"] in SI_UNITS, f"{section}.{f.name}: unit {meta['unit']!r}"
    assert isinstance(meta["doc"], str) and len(meta["doc"].strip()) > 5
    assert set(meta["check"]) <= set(_CONSTRAINTS)


def test_yaml_and_table_comments_lead_with_the_unit() -> None:
    rows = units_table(PegInHoleConfig())
    assert [k for k, _, _ in rows] == [f"{s}.{f.name}" for s, f in ALL_FIELDS]
    for (_, f), (_, value, comment) in zip(ALL_FIELDS, rows, strict=True):
        assert value == f.default
        assert comment.startswith(f"[{f.metadata['unit']}] {f.metadata['doc']}")
    key_lines = [ln for ln in to_commented_yaml(PegInHoleConfig()).splitlines()
                 if ln.startswith("  ")]
    assert len(key_lines) == len(ALL_FIELDS)
    for line in key_lines:
        assert re.search(r"  # \[[^\]]+\] \S", line), line


def test_key_rejects_unknown_constraint() -> None:
    with pytest.raises(TypeError, match="positive"):
        key(1.0, "m", "a length", positive=True)


def _violating(kind: str, arg: Any, default: Any) -> Any:
    """A value of the field's type that breaks constraint `kind` (and nothing it depends on)."""
    return {
        "gt": lambda: type(default)(arg),
        "ge": lambda: type(default)(arg - 1),
        "open_unit_interval": lambda: 1.0,
        "one_of": lambda: "not-" + arg[0],
        "multiple_of": lambda: default + 1,
    }[kind]()


PER_FIELD_CASES = [(section, f.name, kind, _violating(kind, arg, f.default))
                   for section, f in ALL_FIELDS for kind, arg in f.metadata["check"].items()]


def test_every_constraint_kind_is_used_and_tested() -> None:
    assert {kind for _, _, kind, _ in PER_FIELD_CASES} == set(_CONSTRAINTS)


@pytest.mark.parametrize(("section", "name", "kind", "value"), PER_FIELD_CASES,
                         ids=[f"{s}.{n}-{k}" for s, n, k, _ in PER_FIELD_CASES])
def test_violating_a_field_constraint_raises_naming_the_key(section: str, name: str, kind: str,
                                                            value: Any) -> None:
    with pytest.raises(ConfigError,
                       match="^" + re.escape(f"{section}.{name} = {value!r} is invalid: must be ")):
        build_config(**{f"{section}__{name}": value})


@pytest.mark.parametrize(("overrides", "message"), [
    ({"peg_radius_m": 0.0}, "geometry.peg_radius_m = 0.0 is invalid: must be > 0"),
    ({"friction": -0.1}, "geometry.friction = -0.1 is invalid: must be >= 0"),
    ({"gamma": 1.0}, "gac.gamma = 1.0 is invalid: must be in the open interval (0, 1)"),
    ({"mode": "teleport"},
     "approach.mode = 'teleport' is invalid: must be one of ('dmp', 'hover')"),
    ({"ring_segments": 50},
     "geometry.ring_segments = 50 is invalid: must be >= 8 and a multiple of 4"),
    ({"ring_segments": 4},
     "geometry.ring_segments = 4 is invalid: must be >= 8 and a multiple of 4"),
])
def test_constraint_messages(overrides: dict, message: str) -> None:
    """One case per constraint kind, with the exact message format."""
    with pytest.raises(ConfigError, match="^" + re.escape(message) + "$"):
        build_config(**overrides)


@pytest.mark.parametrize(("overrides", "key_name"), [
    ({"solref_timeconst_s": 1e-4}, "contact.solref_timeconst_s"),
    ({"hole_depth_m": 0.004}, "geometry.hole_depth_m"),
    ({"chamfer_m": 0.0125}, "geometry.chamfer_m"),
    ({"surface_outer_radius_m": 0.012}, "geometry.surface_outer_radius_m"),
    ({"peg_length_m": 0.004}, "geometry.peg_length_m"),
    ({"lowpass_cutoff_hz": 140.0}, "sensor.lowpass_cutoff_hz"),
    ({"convergence_window_s": 0.01}, "probe.convergence_window_s"),
    ({"timeout_s": 0.1}, "probe.timeout_s"),
    ({"start_xyz_m": [0.0, 0.0, 0.05]}, "approach.start_xyz_m"),
    ({"start_jitter_m": 0.05}, "approach.start_jitter_m"),
    ({"stiffness_n_per_m": [1e4, 0.0, 2e3]}, "wrist.stiffness_n_per_m[y]"),
    ({"solimp": [0.99, 0.95, 0.0005]}, "contact.solimp"),
    ({"solimp": [0.95, 0.99, 0.0]}, "contact.solimp"),
])
def test_violating_a_relation_raises_naming_the_key(overrides: dict, key_name: str) -> None:
    with pytest.raises(ConfigError, match="^" + re.escape(key_name) + " = "):
        build_config(**overrides)


@pytest.mark.parametrize(("overrides", "message"), [
    ({"max_probes": 2.5}, "episode.max_probes must be an integer"),
    ({"max_probes": float("inf")}, "episode.max_probes must be an integer"),
    ({"gamma": float("nan")}, "gac.gamma must be finite"),
    ({"all_axes": "yes"}, "gac.all_axes must be true or false"),
    ({"solimp": [0.9, 0.99]}, "contact.solimp must be a list of 3 numbers"),
    ({"mode": 1}, "approach.mode must be a string"),
])
def test_wrong_types_raise_naming_the_key(overrides: dict, message: str) -> None:
    with pytest.raises(ConfigError, match="^" + re.escape(message)):
        build_config(**overrides)


def test_overrides_by_key_and_by_section(tmp_path: Path) -> None:
    c = build_config(gamma=0.4, episode__max_probes=5)
    assert c.gac.gamma == 0.4 and c.episode.max_probes == 5
    custom = tmp_path / "c.yaml"
    custom.write_text("gac:\n  gamma: 0.3\n", encoding="utf-8")
    assert build_config(custom, probe_cost=0.1).gac.gamma == 0.3
    assert build_config({"gac": {"gamma": 0.6}}).gac.gamma == 0.6


def test_config_hash_tracks_geometry_not_sensor_noise() -> None:
    base = PegInHoleConfig()
    assert build_config(force_noise_std_n=0.2).config_hash() == base.config_hash()
    assert build_config(radial_clearance_m=0.0005).config_hash() != base.config_hash()


@pytest.mark.parametrize("text", ["gac: [1, 2]\n", "nonsense: {a: 1}\n", ": :\n  - ]\n"])
def test_malformed_yaml_raises(tmp_path: Path, text: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError):
        build_config(path)


def test_missing_file_raises() -> None:
    with pytest.raises(ConfigError, match="not found"):
        build_config("/no/such/config.yaml")


def test_keys_added_later_count_in_the_hash_only_when_set() -> None:
    base = build_config().config_hash()
    assert build_config(observe_transient=False, stop_rule="converged").config_hash() == base
    # a model trained on early-stopped probes must not pass for a converged-probe model
    assert build_config(stop_rule="contact_time").config_hash() != base
    assert build_config(stop_rule="contact_time", contact_time_s=0.02).config_hash() != \
        build_config(stop_rule="contact_time", contact_time_s=0.05).config_hash()
