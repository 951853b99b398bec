"""`pih sweep` and `pih collect --backend ray`: one aggregate however a sweep is run, split or
killed (a Ray worker killed mid-cell, the whole command killed and restarted, the local
backend instead of Ray), the same dataset from Ray tasks as from local workers, and spec
errors as one line.

The sweep is tiny (training sizes 20 and 40 × seeds 0 and 1, gp-regression, 5 episodes, fast
contact): a few seconds per cell. One Ray (2 CPUs) serves the whole module.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from cli import app
from learners.studies.sweep import comparable, load_spec, run_sweep

ROOT = Path(__file__).resolve().parents[1]
FAULTS = Path(__file__).resolve().parent / "faults"  # sitecustomize.py: the kill trigger
KILL_TRIGGER_ENV = "PIH_TEST_KILL_TRIGGER"
RAY_REASON = 'the Ray backend needs the ray extra: pip install -e ".[ray]"'
TINY = """\
name: tiny
set: {contact.model: fast, approach.mode: hover}
grid:
  probes: [20, 40]
  seed: [0, 1]
policies: [gp-regression]
evaluate: {protocol: known-location, episodes: 5, seed: 1000}
"""
ROW_KEYS = {"preset", "set", "seed", "train_probes", "policy", "episodes", "successes",
            "success_rate", "wilson_low", "wilson_high", "mean_probes_success",
            "mean_time_success_s"}
runner = CliRunner()


def quiet(*_: Any) -> None:
    return None


@pytest.fixture(scope="module")
def spec_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("spec") / "tiny.yaml"
    path.write_text(TINY, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def kill_trigger(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Ray with 2 CPUs for the module; its workers inherit the test-only kill trigger's path
    and load tests/faults/sitecustomize.py (both set before `ray.init`), which does nothing
    until a test creates the file."""
    ray = pytest.importorskip("ray", reason=RAY_REASON)
    trigger = tmp_path_factory.mktemp("fault") / "kill-next-cell"
    saved = {key: os.environ.get(key) for key in (KILL_TRIGGER_ENV, "PYTHONPATH")}
    os.environ[KILL_TRIGGER_ENV] = str(trigger)
    os.environ["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(FAULTS), str(ROOT), saved["PYTHONPATH"]) if p)
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield trigger
    ray.shutdown()
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


@pytest.fixture(scope="module")
def reference(kill_trigger: Path, spec_path: Path,
              tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """An uninterrupted run on Ray with 2 workers."""
    out = tmp_path_factory.mktemp("reference")
    got = run_sweep(load_spec(spec_path), out, backend="ray", workers=2, stage=quiet, log=quiet)
    return comparable(got.aggregate)


def test_aggregate_rows_keep_the_schema_other_modules_read(reference: dict[str, Any]) -> None:
    assert len(reference["rows"]) == 4  # 2 sizes × 2 seeds × 1 policy
    assert all(ROW_KEYS <= set(row) for row in reference["rows"])
    assert [(r["train_probes"], r["seed"]) for r in reference["rows"]] == [
        (20, 0), (20, 1), (40, 0), (40, 1)]  # grid order, not the order cells finished
    assert {"spec", "config_hashes", "rows"} <= set(reference)
    assert all(r["episodes"] == 5 for r in reference["rows"])


def test_worker_killed_mid_cell_is_retried_and_ends_with_the_same_aggregate(
        kill_trigger: Path, reference: dict[str, Any], spec_path: Path, tmp_path: Path) -> None:
    kill_trigger.write_text("")  # the first cell past its first chunk of probes SIGKILLs itself
    try:
        got = run_sweep(load_spec(spec_path), tmp_path, backend="ray", workers=2, stage=quiet,
                        log=quiet)
        assert not kill_trigger.exists(), "no worker was killed: the fault never fired"
    finally:
        kill_trigger.unlink(missing_ok=True)
    assert comparable(got.aggregate) == reference


def _session_pids(sid: int) -> list[int]:
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                if os.getsid(int(entry)) == sid:
                    pids.append(int(entry))
            except OSError:  # exited meanwhile
                pass
    return pids


def _finished_cells(out: Path) -> dict[Path, int]:
    """mtime (ns) of every file of every cell whose last stage is written."""
    return {path: path.stat().st_mtime_ns for cell in (out / "cells").glob("*")
            if any(cell.glob("eval-*.json")) for path in cell.iterdir()}


def test_killed_sweep_command_restarted_recomputes_nothing_finished(
        kill_trigger: Path, reference: dict[str, Any], spec_path: Path, tmp_path: Path) -> None:
    """`pih sweep` (its own local Ray) killed with SIGKILL, with every process it started,
    once a cell has finished; the same command on an existing cluster (this module's Ray,
    `--address`) then finishes the rest."""
    import ray

    out = tmp_path / "out"
    command = [sys.executable, "-c", "from cli import app; app()", "sweep", str(spec_path),
               "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(command, cwd=ROOT, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 240  # a wait limit, not a timing target: shared cores
        while not (out / "cells").exists() or not _finished_cells(out):
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
            assert time.monotonic() < deadline, "no cell finished within 240 s"
            time.sleep(0.1)
        os.killpg(proc.pid, signal.SIGKILL)  # the command, its Ray and the cell workers
        proc.wait()
        finished = _finished_cells(out)
    finally:
        for pid in _session_pids(proc.pid):  # nothing it started may outlive the test
            os.kill(pid, signal.SIGKILL)
        if proc.stderr:
            proc.stderr.close()
    assert not (out / "aggregate.json").exists()
    address = ray.get_runtime_context().gcs_address
    done = subprocess.run([*command, "--address", address], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)  # a wait limit: 120 s ran out on loaded cores
    assert done.returncode == 0, done.stderr[-2000:]
    n_finished = len({path.parent for path in finished})
    assert f"{n_finished} finished before, {4 - n_finished} to run" in done.stdout
    aggregate = json.loads((out / "aggregate.json").read_text(encoding="utf-8"))
    assert comparable(aggregate) == reference
    assert aggregate["run"]["cells_run"] == 4 - n_finished
    assert {path: path.stat().st_mtime_ns for path in finished} == finished  # not recomputed


def test_local_backend_gives_the_ray_aggregate_and_says_when_ray_is_missing(
        reference: dict[str, Any], spec_path: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    import learners.studies.sweep as sweep

    monkeypatch.setattr(sweep, "_ray_available", lambda: False)
    notes: list[str] = []
    got = run_sweep(load_spec(spec_path), tmp_path, workers=2, stage=quiet, log=notes.append)
    assert notes == ['Ray is not installed (pip install -e ".[ray]"): running the cells in '
                     'local processes']
    assert got.aggregate["run"]["backend"] == "local"
    assert comparable(got.aggregate) == reference


def test_collect_on_ray_writes_the_local_backends_file(kill_trigger: Path,
                                                       tmp_path: Path) -> None:
    files = {}
    for backend in ("local", "ray"):
        files[backend] = tmp_path / f"{backend}.npz"
        result = runner.invoke(app, ["collect", "--n", "40", "--chunk-size", "10", "--workers",
                                     "2", "--backend", backend, "--set", "model=fast",
                                     "--out", str(files[backend])])
        assert result.exit_code == 0, result.output
    with np.load(files["local"]) as local, np.load(files["ray"]) as ray:
        assert set(local.files) == set(ray.files)
        for key in local.files:
            if key != "meta":
                np.testing.assert_array_equal(local[key], ray[key], err_msg=key)
        meta_local, meta_ray = json.loads(str(local["meta"])), json.loads(str(ray["meta"]))
    assert meta_local.pop("created") != "" and meta_ray.pop("created") != ""
    assert meta_local == meta_ray


def assert_one_line_error(result: Any, message: str) -> None:
    assert result.exit_code == 2, result.output
    errors = [line for line in result.output.splitlines() if line.startswith("Error: ")]
    assert len(errors) == 1 and message in errors[0], result.output
    assert "Traceback" not in result.output


@pytest.mark.parametrize(("edit", "message"), [
    ({"budget": 3}, "unknown key budget; expected one of"),
    ({"grid": {}}, "grid is empty; give at least grid.probes"),
    ({"grid": {"probes": []}}, "grid.probes is empty"),
    ({"grid": {"probes": [20, 20]}}, "grid.probes lists 20 twice"),
    ({"grid": {"probes": [10]}}, "grid.probes: 10 is not an integer >= 20"),
    ({"grid": {"probes": [20], "sizes": [1]}}, "unknown key grid.sizes"),
    ({"policies": ["gp-magic"]}, "unknown policy 'gp-magic'"),
    ({"grid": {"probes": [20], "preset": ["tiltd"]}}, "grid.preset: unknown config preset "
                                                      "'tiltd'"),
    ({"grid": {"probes": [20], "set": {"contact.model": ["fast", "soft"]}}},
     "grid contact.model='soft': contact.model = 'soft' is invalid"),
    ({"evaluate": {"protocol": "moving"}}, "evaluate.protocol 'moving' is unknown"),
])
def test_spec_errors_are_one_line_with_exit_2(edit: dict[str, Any], message: str,
                                              tmp_path: Path) -> None:
    import yaml

    spec = {**yaml.safe_load(TINY), **edit}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(spec), encoding="utf-8")
    result = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "out")])
    assert_one_line_error(result, f"{path}: {message}")
    assert not (tmp_path / "out").exists()  # refused before anything ran


def test_shipped_spec_is_valid_and_names_its_outputs(tmp_path: Path) -> None:
    """The files the spec's header promises are the ones the sweep writes from it, and the
    committed copies came from this spec (their aggregate records it)."""
    from learners.studies.sweep import write_outputs

    path = ROOT / "configs" / "sweeps" / "sample-efficiency.yaml"
    spec = load_spec(path)
    assert spec.probes == (50, 100, 200, 400, 800, 1200) and spec.seeds == (0, 1, 2)
    assert spec.policies == ("gp-sign", "gp-regression") and spec.episodes == 100
    assert spec.set["contact.model"] == "fast" and spec.results == "results"
    header = " ".join(line for line in path.read_text().splitlines() if line.startswith("#"))
    promised = {name.rstrip(",.") for name in header.split() if name.startswith("results/")}
    committed = json.loads((ROOT / "results" / "sample_efficiency.json").read_text())
    assert committed["spec"] == spec.to_dict()
    write_outputs(committed, tmp_path / "work", tmp_path / spec.results)
    written = {f"results/{p.name}" for p in (tmp_path / "results").iterdir()}
    assert promised and written - {"results/README.md"} == promised
    assert all((ROOT / name).is_file() for name in promised)
