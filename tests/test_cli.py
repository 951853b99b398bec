"""The CLI is a thin shell: check it wires arguments to the library and reports errors."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cli import app

runner = CliRunner()


def test_help_lists_commands() -> None:
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    assert "probe" in result.output and "config" in result.output


def test_evaluate_help_names_every_policy() -> None:
    from learners.policies.core import POLICY_NAMES

    result = runner.invoke(app, ["evaluate", "--help"], env={"COLUMNS": "400"})
    assert result.exit_code == 0
    text = re.sub(r"-\n\s+", "-", result.output.replace("│", " "))  # click wraps at hyphens
    text = " ".join(text.split())
    assert [n for n in POLICY_NAMES if f" {n} " not in text and f" {n}," not in text] == []


def test_config_prints_units_and_applies_overrides() -> None:
    result = runner.invoke(app, ["config", "--set", "gamma=0.4"])
    assert result.exit_code == 0
    assert "gamma: 0.4" in result.output and "m/(N·s)" in result.output


def assert_one_line_error(result: object, message: str) -> None:
    """A CLI error is click's usage exit (2) with one "Error: ..." line naming the problem,
    and no Python traceback."""
    assert result.exit_code == 2, result.output
    errors = [line for line in result.output.splitlines() if line.startswith("Error: ")]
    assert len(errors) == 1 and message in errors[0], result.output
    assert "Traceback" not in result.output
    assert isinstance(result.exception, SystemExit)


def test_bad_override_is_a_clear_error() -> None:
    result = runner.invoke(app, ["config", "--set", "gamma=2"])
    assert_one_line_error(result, "gac.gamma = 2.0 is invalid")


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
    # Equal to 1e-12 m rather than byte for byte: the last printed digit of a float64 moves
    # with the BLAS kernel numpy picks on this CPU (seen: 1 ulp on 1.28 s of 451 samples).
    regenerated = np.loadtxt(out, delimiter=",", skiprows=1)
    shipped = np.loadtxt(SHIPPED_DEMONSTRATION, delimiter=",", skiprows=1)
    assert regenerated.shape == shipped.shape
    np.testing.assert_allclose(regenerated, shipped, rtol=0, atol=1e-12)
    assert plot.stat().st_size > 10_000


def test_demo_plot_rejects_a_malformed_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    rows = [f"{0.01 * i},0,0,{'nan' if i == 7 else 0.001 * i}" for i in range(20)]
    bad.write_text("t,x,y,z\n" + "\n".join(rows) + "\n", encoding="utf-8")
    result = runner.invoke(app, ["demo", "--plot", str(tmp_path / "p.png"),
                                 "--demonstration", str(bad)])
    assert_one_line_error(result, "positions contain NaN or inf (first at sample 7)")


def test_collect_train_evaluate_from_the_cli(tmp_path: Path) -> None:
    data, model, results = tmp_path / "p.npz", tmp_path / "m.npz", tmp_path / "res"
    got = runner.invoke(app, ["collect", "--out", str(data), "--n", "40", "--workers", "1"])
    assert got.exit_code == 0, got.output
    got = runner.invoke(app, ["collect", "--out", str(data), "--n", "40", "--workers", "1"])
    assert got.exit_code != 0 and "overwrite" in got.output  # never clobbers silently
    got = runner.invoke(app, ["train", "--data", str(data), "--out", str(model)])
    assert got.exit_code == 0, got.output
    assert "sign accuracy" in got.output and model.exists()
    got = runner.invoke(app, ["evaluate", "--policy", "gp-regression", "--episodes", "2",
                              "--model", str(model), "--results", str(results)])
    assert got.exit_code == 0, got.output
    assert "| known-location | gp-regression |" in got.output
    assert (results / "eval_known-location_gp-regression.json").exists()


def test_evaluate_refuses_a_model_for_another_geometry(tmp_path: Path) -> None:
    data, model = tmp_path / "p.npz", tmp_path / "m.npz"
    assert runner.invoke(app, ["collect", "--out", str(data), "--n", "30", "--workers", "1",
                               "--set", "radial_clearance_m=0.0015"]).exit_code == 0
    assert runner.invoke(app, ["train", "--data", str(data), "--out", str(model)]).exit_code == 0
    got = runner.invoke(app, ["evaluate", "--policy", "gp-sign", "--episodes", "1",
                              "--model", str(model), "--results", str(tmp_path)])
    assert got.exit_code != 0 and "config_hash" in got.output
    with pytest.warns(UserWarning, match="loading anyway"):
        got = runner.invoke(app, ["evaluate", "--policy", "gp-sign", "--episodes", "1",
                                  "--force", "--model", str(model), "--results", str(tmp_path)])
    assert got.exit_code == 0, got.output


def test_evaluate_refuses_a_model_trained_under_another_sensor(tmp_path: Path) -> None:
    """config_hash leaves the sensor out, so a noise-free model would run on a noisy sensor
    unchecked: evaluate compares the stored training sensor with this one (issue 21). A GP
    fitted with the input floor (the default) is only warned about, naming what it reads; one
    fitted with the old scaling is refused."""
    data, model, old = tmp_path / "p.npz", tmp_path / "m.npz", tmp_path / "old.npz"
    assert runner.invoke(app, ["collect", "--out", str(data), "--n", "30",
                               "--workers", "1"]).exit_code == 0
    assert runner.invoke(app, ["train", "--data", str(data), "--out", str(model)]).exit_code == 0
    assert runner.invoke(app, ["train", "--data", str(data), "--out", str(old),
                               "--no-input-floor"]).exit_code == 0
    evaluate = ["evaluate", "--policy", "gp-sign", "--episodes", "1", "--results",
                str(tmp_path), "--set", "force_noise_std_n=0.1", "--model"]
    with pytest.warns(UserWarning, match=r"sensor\.force_noise_std_n.*it reads only Mx, My"):
        got = runner.invoke(app, [*evaluate, str(model)])
    assert got.exit_code == 0, got.output
    noisy = [*evaluate, str(old)]
    got = runner.invoke(app, noisy)
    assert got.exit_code == 2, got.output
    text = _message(got.output)
    assert "trained under another sensor" in text and "Traceback" not in got.output
    assert "sensor.force_noise_std_n: 0.0 in training, 0.1 here" in text
    with pytest.warns(UserWarning, match=r"sensor\.force_noise_std_n.*loading anyway"):
        got = runner.invoke(app, noisy + ["--force"])
    assert got.exit_code == 0, got.output


def test_training_sensor_check_on_an_rl_policy_stored_before_the_new_keys() -> None:
    """The RL path: tests/data/legacy_policy.npz stored its config before sample_rate_hz and
    the per-axis noise keys existed; it loads under the nominal sensor (the keys it lacks are
    their defaults) and is refused under a noisy one, or with force loaded with a warning."""
    from learners.evaluation.evaluate import EvaluationError, _load_model
    from peg_env.config import build_config

    policy = Path(__file__).parent / "data" / "legacy_policy.npz"
    then = {"contact__margin_m": 0.0}  # its contact physics (issue 21 made 5 µm the default)
    assert "sample_rate_hz" not in _load_model(policy, build_config(**then)).config["sensor"]
    with pytest.raises(EvaluationError, match=r"sensor\.force_noise_std_n: 0\.0 in training, "
                                              r"0\.1 here"):
        _load_model(policy, build_config(force_noise_std_n=0.1, **then))
    with pytest.warns(UserWarning, match=r"sensor\.sample_rate_hz: 0\.0 in training, 100\.0"):
        _load_model(policy, build_config("ft300", **then).replace(pose_repeatability_m=0.0),
                    force=True)


# -- evaluate, reproduce and bench: parallel episodes, config options, one-line errors -------

def _message(output: str) -> str:
    """The output with typer's error box and line wrapping undone (one line per message)."""
    return " ".join(output.translate({ord(c): " " for c in "│╭╮╰╯─"}).split())


def _refused(args: list[str], message: str) -> None:
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert message in _message(result.output)
    assert "Traceback" not in result.output


def test_evaluate_gives_the_same_episodes_for_any_worker_count(tmp_path: Path) -> None:
    import json

    episodes = {}
    for workers in ("1", "2"):
        got = runner.invoke(app, ["evaluate", "--policy", "lfd", "--episodes", "2",
                                  "--workers", workers, "--set", "mode=hover",
                                  "--results", str(tmp_path / workers)])
        assert got.exit_code == 0, got.output
        path = tmp_path / workers / "eval_known-location_lfd.json"
        episodes[workers] = json.loads(path.read_text())["episodes"]
    assert episodes["1"] == episodes["2"] and len(episodes["1"]) == 2


def test_evaluate_header_is_the_whole_command(tmp_path: Path) -> None:
    """The Markdown names every option that shapes its numbers (a table whose header drops
    --config or --set cannot be reproduced from it), and the config's hash."""
    import shlex

    from peg_env.config import build_config

    shift = "grasp_offset_m=[0.001, 0.0]"  # a value with a space: the header quotes it
    got = runner.invoke(app, ["evaluate", "--policy", "lfd", "--episodes", "1", "--seed", "3",
                              "--config", "tilted", "--set", "mode=hover", "--set", shift,
                              "--workers", "1", "--results", str(tmp_path)])
    assert got.exit_code == 0, got.output
    lines = (tmp_path / "eval_known-location_lfd.md").read_text().splitlines()
    assert lines[0] == ("Command: pih evaluate --policy lfd --protocol known-location "
                        f"--episodes 1 --seed 3 --config tilted --set mode=hover --set '{shift}'")
    assert shlex.split(lines[0].removeprefix("Command: "))[-2:] == ["--set", shift]
    expected = build_config("tilted", mode="hover", grasp_offset_m=[0.001, 0.0])
    assert lines[2] == f"Config hash: `{expected.config_hash()}`"


@pytest.mark.parametrize(("extra", "message"), [
    (["--policy", "telepathy"], "unknown policy 'telepathy'"),
    (["--policy", "gp-sign"], "policy 'gp-sign' needs a trained model"),
    (["--policy", "lfd", "--protocol", "sideways"], "unknown protocol 'sideways'"),
    (["--policy", "lfd", "--model", "/nonexistent/m.npz"], "no such model file"),
    (["--policy", "lfd", "--workers", "0"], "'--workers': Input should be greater than or"),
    (["--policy", "lfd", "--set", "gamma=2"], "gac.gamma"),
    (["--policy", "lfd", "--minari", "pih/lfd"], "must look like [namespace/]name-vN"),
])
def test_evaluate_bad_input_is_one_message(extra: list[str], message: str,
                                           tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                           ) -> None:
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    if "--minari" in extra:
        pytest.importorskip("minari", reason="minari not installed (pip install 'pih[minari]')")
    _refused(["evaluate", "--episodes", "1", "--results", str(tmp_path / "res"), *extra],
             message)
    assert not (tmp_path / "res").exists()


def test_evaluate_refuses_a_bad_protocols_file_and_results_path(tmp_path: Path) -> None:
    protocols = tmp_path / "protocols.yaml"
    protocols.write_text("- not\n- a mapping\n")
    _refused(["evaluate", "--policy", "lfd", "--protocols", str(protocols)],
             "expected a mapping")
    protocols.write_text("known_location_episodes: 3\nshoe_size: 44\n")
    _refused(["evaluate", "--policy", "lfd", "--protocols", str(protocols)],
             "unknown protocol keys ['shoe_size']")
    (tmp_path / "file").write_text("")
    _refused(["evaluate", "--policy", "lfd", "--results", str(tmp_path / "file")], "is a file")


def test_evaluate_minari_spiral_is_refused(tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("minari", reason="minari not installed (pip install 'pih[minari]')")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    _refused(["evaluate", "--policy", "spiral", "--minari", "pih/spiral-v0",
              "--results", str(tmp_path / "res")], "step-based policies only")


def test_evaluate_records_a_minari_dataset(tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    minari = pytest.importorskip("minari",
                                 reason="minari not installed (pip install 'pih[minari]')")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    got = runner.invoke(app, ["evaluate", "--policy", "lfd", "--episodes", "1", "--workers", "1",
                              "--set", "mode=hover", "--results", str(tmp_path / "res"),
                              "--minari", "pih/lfd-v0"])
    assert got.exit_code == 0, got.output
    assert "wrote Minari dataset pih/lfd-v0 (1 episodes)" in got.output
    dataset = minari.load_dataset("pih/lfd-v0")
    assert dataset.total_episodes == 1 and dataset.total_steps == 10  # lfd: max_probes
    _refused(["evaluate", "--policy", "lfd", "--episodes", "1", "--minari", "pih/lfd-v0",
              "--results", str(tmp_path / "res")], "already exists")


def test_reproduce_takes_config_and_set() -> None:
    result = runner.invoke(app, ["reproduce", "--help"])
    assert result.exit_code == 0
    assert "--config" in result.output and "--set" in result.output


def test_reproduce_bad_input_is_one_message(tmp_path: Path) -> None:
    _refused(["reproduce", "--quick", "--set", "gamma=2", "--results", str(tmp_path / "r"),
              "--work", str(tmp_path / "w")], "gac.gamma")
    _refused(["reproduce", "--quick", "--set", "gamma", "--results", str(tmp_path / "r")],
             "--set expects KEY=VALUE")
    (tmp_path / "file").write_text("")
    _refused(["reproduce", "--quick", "--results", str(tmp_path / "file")], "is a file")
    _refused(["reproduce", "--quick", "--workers", "0"],
             "'--workers': Input should be greater than or equal to 1")
    assert not (tmp_path / "r").exists() and not (tmp_path / "w").exists()


def test_reproduce_passes_the_resolved_config(monkeypatch: pytest.MonkeyPatch,
                                              tmp_path: Path) -> None:
    import learners.studies.reproduce

    seen = {}

    def fake(results, work, sizes, **kwargs):  # the pipeline itself takes minutes
        seen.update(kwargs, results=results, work=work)
        return {}

    monkeypatch.setattr(learners.studies.reproduce, "reproduce", fake)
    result = runner.invoke(app, ["reproduce", "--quick", "--set", "gamma=0.4", "--workers", "2",
                                 "--results", str(tmp_path / "r"), "--work", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert seen["config"].gac.gamma == 0.4 and seen["workers"] == 2
    assert seen["command"] == "pih reproduce --quick --set gamma=0.4 --seed 0"
    assert seen["work"] == tmp_path / "quick"


def test_bench_bad_input_is_one_message(tmp_path: Path) -> None:
    _refused(["bench", "--only", "raw,teleport"], "unknown sections ['teleport']")
    _refused(["bench", "--eval-episodes", "3"],
             "'--eval-episodes': Input should be greater than or equal to 10")
    _refused(["bench", "--out", str(tmp_path)], "is a directory")


# -- watching episodes (issue 21): videos and the frame strip -------------------------------

def _needs_offscreen_gl() -> None:
    import os

    if os.environ.get("MUJOCO_GL") not in ("egl", "osmesa"):
        pytest.skip("off-screen rendering needs MUJOCO_GL=egl or osmesa on this machine")


def test_evaluate_video_without_moviepy_is_one_line(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "moviepy", None)  # as if pih[video] were not installed
    result = runner.invoke(app, ["evaluate", "--policy", "analytic", "--episodes", "1",
                                 "--video", str(tmp_path / "v"), "--results", str(tmp_path)])
    assert_one_line_error(result, "--video needs moviepy: pip install 'pih[video]'")
    assert not (tmp_path / "v").exists()


def test_evaluate_writes_a_video_per_episode(tmp_path: Path) -> None:
    _needs_offscreen_gl()
    pytest.importorskip("moviepy", reason="needs pih[video] (moviepy)")
    from moviepy import VideoFileClip

    got = runner.invoke(app, ["evaluate", "--policy", "lfd", "--episodes", "1", "--workers",
                              "1", "--video", str(tmp_path / "v"), "--results", str(tmp_path),
                              "--set", "mode=hover"])
    assert got.exit_code == 0, got.output
    video = tmp_path / "v" / "lfd-known-location-episode-0.mp4"
    with VideoFileClip(str(video)) as clip:
        assert clip.duration * clip.fps > 10  # frames during the probe, not one per step


def test_render_strip_writes_the_png(tmp_path: Path) -> None:
    _needs_offscreen_gl()
    out = tmp_path / "strip.png"
    got = runner.invoke(app, ["render-strip", "--out", str(out)])
    assert got.exit_code == 0, got.output
    assert "insertion: analytic inserted" in got.output
    assert "3° tilted hole: analytic diverged" in got.output
    assert out.stat().st_size > 50_000
