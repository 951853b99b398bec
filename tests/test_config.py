"""Configuration: the shipped YAML is the defaults, overrides and validation name keys."""

from __future__ import annotations

from pathlib import Path

import pytest

from peg_env.config import ConfigError, PegInHoleConfig, build_config, to_commented_yaml

PAPER_YAML = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"


def test_paper_yaml_equals_defaults() -> None:
    assert build_config(PAPER_YAML) == PegInHoleConfig()


def test_paper_yaml_is_what_the_generator_writes() -> None:
    """configs/paper.yaml is written by `pih config > configs/paper.yaml`; keep them in sync."""
    text = PAPER_YAML.read_text(encoding="utf-8")
    assert text == to_commented_yaml(PegInHoleConfig())


def test_every_key_has_a_unit_comment() -> None:
    for line in PAPER_YAML.read_text(encoding="utf-8").splitlines()[1:]:
        if line.startswith("  "):
            assert "#" in line and len(line.split("#", 1)[1].strip()) > 2, line


def test_paper_numbers() -> None:
    c = PegInHoleConfig()
    assert c.geometry.peg_radius_m * 2 == pytest.approx(0.020)
    assert c.geometry.hole_radius_m * 2 == pytest.approx(0.022)
    assert c.wrist.stiffness_n_per_m == (10000.0, 10000.0, 2000.0)
    assert c.wrist.control_rate_hz == 280.0
    assert c.episode.max_probes == 10 and c.episode.divergence_limit_m == pytest.approx(0.015)
    assert c.episode.offset_range_m == pytest.approx(c.geometry.peg_radius_m)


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
