"""Data collection: determinism across workers, crash-and-resume, tamper detection."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from learners.data.collect import TRACE_RATE_HZ, DatasetError, collect, load_dataset, uniform_plan
from peg_env.config import build_config

N, CHUNK = 24, 4
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "probes.npz"
    collect(uniform_plan(build_config(), N, seed=5, chunk_size=CHUNK), out, workers=1)
    return out


def _arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files if k != "meta"}


def _meta(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as data:
        return json.loads(str(data["meta"]))


def _same_dataset(a: Path, b: Path) -> None:
    arrays_a, arrays_b = _arrays(a), _arrays(b)
    assert arrays_a.keys() == arrays_b.keys()
    for key in arrays_a:
        assert np.array_equal(arrays_a[key], arrays_b[key]), key
    meta_a, meta_b = _meta(a), _meta(b)
    for meta in (meta_a, meta_b):
        meta.pop("created")
    assert meta_a == meta_b


def test_dataset_is_self_describing_and_plain_numpy(reference: Path) -> None:
    data = load_dataset(reference)
    assert len(data) == N and data.wrench.shape == (N, 6) and data.offset.shape == (N, 2)
    r = build_config().episode.offset_range_m
    assert np.all(np.abs(data.offset) <= r)
    assert data.meta["config_hash"] == build_config().config_hash()
    assert data.meta["seed"] == 5 and data.meta["schema_version"] == 1
    assert data.converged[~data.inserted].all()  # every probe on the rim settled
    raw = np.load(reference, allow_pickle=False)  # what a user without pih does
    assert raw["wrench"].dtype == np.float64


def test_two_workers_give_the_identical_dataset(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "two.npz"
    collect(uniform_plan(build_config(), N, seed=5, chunk_size=CHUNK), out, workers=2)
    _same_dataset(reference, out)


def test_killed_collection_resumes_to_the_identical_dataset(reference: Path,
                                                            tmp_path: Path) -> None:
    out = tmp_path / "killed.npz"
    parts = out.with_name(out.name + ".parts")
    cmd = [sys.executable, "-c", "from cli import app; app()", "collect", "--out", str(out),
           "--n", str(N), "--seed", "5", "--workers", "1", "--chunk-size", str(CHUNK)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(parts.glob("chunk_*.npz"))) < 2:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(list(parts.glob("chunk_*.npz")))
    assert not out.exists() and 2 <= done < N // CHUNK, done
    with pytest.raises(FileExistsError, match="resume"):
        collect(uniform_plan(build_config(), N, seed=5, chunk_size=CHUNK), out, workers=1)
    with pytest.raises(DatasetError, match="different collection"):
        collect(uniform_plan(build_config(), N, seed=6, chunk_size=CHUNK), out, resume=True)
    collect(uniform_plan(build_config(), N, seed=5, chunk_size=CHUNK), out, workers=1,
            resume=True)
    assert not parts.exists()
    _same_dataset(reference, out)


def test_truncated_file_is_rejected(reference: Path, tmp_path: Path) -> None:
    bad = tmp_path / "truncated.npz"
    bad.write_bytes(reference.read_bytes()[: reference.stat().st_size // 2])
    with pytest.raises(DatasetError, match="truncated or corrupt"):
        load_dataset(bad)


def test_tampered_file_is_rejected(reference: Path, tmp_path: Path) -> None:
    arrays = _arrays(reference)
    arrays["offset"][3, 0] += 1e-4
    bad = tmp_path / "tampered.npz"
    np.savez(bad, meta=np.array(json.dumps(_meta(reference))), **arrays)
    with pytest.raises(DatasetError, match="checksum"):
        load_dataset(bad)


def test_missing_metadata_is_rejected(reference: Path, tmp_path: Path) -> None:
    bad = tmp_path / "nometa.npz"
    np.savez(bad, **_arrays(reference))
    with pytest.raises(DatasetError, match="meta"):
        load_dataset(bad)


def test_traces_are_stored_downsampled(tmp_path: Path) -> None:
    out = tmp_path / "traces.npz"
    collect(uniform_plan(build_config(), 3, seed=1, traces=True), out, workers=1)
    data = load_dataset(out)
    assert data.traces is not None
    wrench, length = data.traces["trace_wrench"], data.traces["trace_length"]
    assert wrench.dtype == np.float32 and wrench.shape[0] == 3
    i = int(np.argmax(length))
    assert abs(wrench[i, length[i] - 1, 2] - data.wrench[i, 2]) < 0.1  # ends at the result
    # at the rate the file declares (28 Hz, every 10th 280 Hz tick), over the whole probe
    rate = data.meta["trace_rate_hz"]
    assert rate == TRACE_RATE_HZ == build_config().wrist.control_rate_hz / 10
    for k in range(3):
        t = data.traces["trace_time_s"][k, :length[k]]
        np.testing.assert_allclose(np.diff(t), 1 / rate, rtol=1e-5)
        assert abs(length[k] - data.duration_s[k] * rate) <= 1


def test_dataset_stores_each_probes_drawn_variant(tmp_path) -> None:
    from learners.data.collect import collect, load_dataset, uniform_plan
    from peg_env.config import build_config

    config = build_config("friction")  # friction drawn per episode, i.e. per probe here
    data = load_dataset(collect(uniform_plan(config, 6, seed=1, chunk_size=3),
                                tmp_path / "f.npz", workers=1))
    names = data.meta["variant_names"]
    friction = data.variant[:, names.index("friction")]
    lo, hi = config.variation.friction_range
    assert np.all((friction >= lo) & (friction <= hi)) and np.unique(friction).size == 6


# uniform_plan(build_config(), 24, seed=5): sha256 of its offsets' then probe seeds' bytes at
# a5c9173, before the hole region existed (the default plan must not move).
DEFAULT_PLAN_SHA256 = "e4f0e96f1e776081d20da65422cf3d900ee2871ad1d09e28bd91c6958587bc28"


def _plan_digest(plan) -> str:
    import hashlib

    return hashlib.sha256(plan.offsets.tobytes() + plan.probe_seeds.tobytes()).hexdigest()


def test_default_plan_keeps_the_hole_nominal_and_its_draws(reference: Path) -> None:
    plan = uniform_plan(build_config(), N, seed=5, chunk_size=CHUNK)
    assert plan.hole_xy is None and _plan_digest(plan) == DEFAULT_PLAN_SHA256
    assert "hole_xy" not in _arrays(reference) and load_dataset(reference).hole_xy is None


def test_hole_region_draws_the_hole_per_probe_and_probes_there(tmp_path: Path) -> None:
    from learners.data import collect as collect_module

    config = build_config()
    nominal = uniform_plan(config, 200, seed=5)
    moved = uniform_plan(config, 200, seed=5, hole_region_m=(0.12, 0.10))
    # same offsets and seeds: only the hole differs; uniform over the 12 x 10 cm rectangle
    assert _plan_digest(moved) == _plan_digest(nominal)
    assert moved.fingerprint() != nominal.fingerprint()
    holes = moved.hole_xy
    assert holes.shape == (200, 2)
    assert np.all(np.abs(holes) <= [0.06, 0.05]) and np.all(np.ptp(holes, axis=0) > [0.1, 0.08])
    # each probe's reset puts the hole where the plan says (the env's own record of it)
    collect_module._worker_init(config.to_dict())
    env = collect_module._WORKER_ENV
    for k in range(2):
        job = (0, moved.offsets[k:k + 1], moved.probe_seeds[k:k + 1], False, TRACE_RATE_HZ,
               holes[k:k + 1])
        collect_module._run_chunk(job)
        np.testing.assert_array_equal(env.physics.data.mocap_pos[env.physics._mocap][:2],
                                      holes[k])
    # the file stores the positions; the wrist's physics do not depend on them (results/
    # README.md), so its wrenches at the same offsets match the nominal collection's (to
    # rounding in the contact solve, ~1e-5 N)
    small = uniform_plan(config, 3, seed=5, hole_region_m=(0.12, 0.10))
    data = load_dataset(collect(small, tmp_path / "moved.npz", workers=1))
    np.testing.assert_array_equal(data.hole_xy, small.hole_xy)
    plain = load_dataset(collect(uniform_plan(config, 3, seed=5), tmp_path / "nominal.npz",
                                 workers=1))
    np.testing.assert_allclose(data.wrench, plain.wrench, atol=1e-4)  # N, N·m (5 N push)
    np.testing.assert_array_equal(data.offset, plain.offset)


@pytest.mark.parametrize("region", [(0.1,), (-0.01, 0.1), (float("nan"), 0.1)])
def test_bad_hole_region_is_refused(region) -> None:
    with pytest.raises(ValueError, match="hole_region_m"):
        uniform_plan(build_config(), 5, seed=0, hole_region_m=region)


def test_resume_hint_repeats_the_hole_region() -> None:
    from cli import _resume_command

    hint = _resume_command(Path("p.npz"), 10, 0, False, 25, "panda", None,
                           hole_region=(0.12, 0.1))
    assert "--hole-region 0.12 0.1 " in hint
