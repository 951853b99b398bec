"""The CLI is a thin shell: check it wires arguments to the library and reports errors."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from cli import app

runner = CliRunner()


def test_help_lists_commands() -> None:
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    assert "probe" in result.output and "config" in result.output


def test_config_prints_units_and_applies_overrides() -> None:
    result = runner.invoke(app, ["config", "--set", "gamma=0.4"])
    assert result.exit_code == 0
    assert "gamma: 0.4" in result.output and "m/(N·s)" in result.output


def test_bad_override_is_a_clear_error() -> None:
    result = runner.invoke(app, ["config", "--set", "gamma=2"])
    assert result.exit_code != 0
    assert "gac.gamma" in result.output


def test_probe_prints_wrench_and_writes_plot(tmp_path: Path) -> None:
    plot = tmp_path / "probe.png"
    result = runner.invoke(app, ["probe", "--dx", "0.004", "--dy", "0", "--plot", str(plot),
                                 "--duration", "0.6"])
    assert result.exit_code == 0, result.output
    assert "Fz = +4.9" in result.output and "converged=True" in result.output
    assert plot.stat().st_size > 10_000


def test_demo_regenerates_the_shipped_demonstration(tmp_path: Path) -> None:
    from peg_env.approach import SHIPPED_DEMONSTRATION

    out, plot = tmp_path / "demo.csv", tmp_path / "dmp.png"
    result = runner.invoke(app, ["demo", "--out", str(out), "--plot", str(plot)])
    assert result.exit_code == 0, result.output
    assert out.read_text(encoding="utf-8") == SHIPPED_DEMONSTRATION.read_text(encoding="utf-8")
    assert plot.stat().st_size > 10_000


def test_demo_plot_rejects_a_malformed_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y,z\n0,0,0,0\n1,0,0,nan\n", encoding="utf-8")
    result = runner.invoke(app, ["demo", "--plot", str(tmp_path / "p.png"),
                                 "--demonstration", str(bad)])
    assert result.exit_code != 0
