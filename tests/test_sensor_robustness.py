"""`pih sensor-study` (learners.studies.sensor_robustness): its conditions come from the FT 300's
preset, its configs carry them, and a rerun recomputes nothing it has."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from learners.studies import sensor_robustness as study
from peg_env.config import PegInHoleConfig


def test_conditions_scale_the_ft300_figures() -> None:
    ft = study.ft300_figures()
    assert ft == {"force_noise_std_n": 0.1, "torque_noise_std_nm": 0.005,
                  "force_resolution_n": 0.01, "torque_resolution_nm": 0.001}
    settings = study.StudySettings(noise_multiples=(0.0, 2.0), step_multiples=(10.0,),
                                   presets=("hex-e",))
    got = study.conditions(settings)
    assert [c.key for c in got] == ["noise-0x", "noise-2x", "step-10x", "hex-e"]
    noisy = study.condition_config(got[1], settings).sensor
    assert noisy.force_noise_std_n == pytest.approx(0.2)
    assert noisy.torque_noise_std_nm == pytest.approx(0.01)
    assert noisy.force_resolution_n == 0.0  # one effect at a time
    stepped = study.condition_config(got[2], settings).sensor
    assert stepped.force_resolution_n == pytest.approx(0.1)
    assert stepped.torque_resolution_nm == pytest.approx(0.01)
    assert stepped.force_noise_std_n == 0.0
    preset = study.condition_config(got[3], settings)
    assert preset.sensor.fz_noise_std_n == pytest.approx(0.15)  # HEX-E's own Fz figure
    assert preset.approach.mode == "hover" and preset.contact.model == "fast"
    assert study.condition_config(got[0], settings).to_dict()["sensor"] == \
        PegInHoleConfig().to_dict()["sensor"]


def _fake_summary(policy: str, successes: int, episodes: int) -> dict[str, Any]:
    return {"policy": policy, "episodes": episodes, "successes": successes,
            "success_rate": successes / episodes, "wilson95": [0.1, 0.9], "failures": {}}


def test_resumes_without_recomputing_and_writes_the_report(tmp_path: Path, monkeypatch) -> None:
    calls: list[str] = []

    def fake_train(settings, work, workers, progress):  # no simulation in this test
        return {name: work / f"model-{name}.npz" for name in study.SCALINGS}

    def fake_evaluate(config, policies, protocol, episodes, seed, *, results, stem, **_):
        calls.append(stem)
        (results / f"{stem}.json").write_text(json.dumps(
            {"summaries": [_fake_summary(p, episodes // 2, episodes) for p in policies]}))

    monkeypatch.setattr(study, "_train", fake_train)
    monkeypatch.setattr("learners.evaluation.evaluate.evaluate_policies", fake_evaluate)
    monkeypatch.setattr(study, "_model_summary", lambda path: {
        "active_inputs": [False, False, False, True, True, False],
        "held_out": {"sign_acc_x": 0.99, "sign_acc_y": 0.98, "rmse_x": 6e-4, "rmse_y": 7e-4}})
    metrics = {"sign_acc_x": 0.9, "sign_acc_y": 0.9, "rmse_x": 1e-3, "rmse_y": 1e-3}
    (tmp_path / "work").mkdir()
    (tmp_path / "work" / "inputs.json").write_text(json.dumps({
        "std": [0.01] * 6, "active": [False] * 3 + [True, True, False],
        "length_scales": {"regressor x": [None] * 3 + [0.008, 0.002, None]},
        "full": metrics, "removed": {"Mx": metrics, "My": metrics}}))
    settings = study.StudySettings(noise_multiples=(0.0, 1.0), step_multiples=(3.0,),
                                   presets=("ft300",), sweep_episodes=4, preset_episodes=8)
    first = study.run_sensor_study(settings, tmp_path / "work", tmp_path / "results",
                                   log=lambda _: None)
    assert len(calls) == 8  # 4 conditions x 2 scalings
    assert "eval-ft300-floor-8" in calls and "eval-ft300-std-4" in calls
    again = study.run_sensor_study(settings, tmp_path / "work", tmp_path / "results",
                                   log=lambda _: None)
    assert len(calls) == 8 and again["rows"] == first["rows"]
    policies = {r["policy"] for r in first["rows"]}
    assert policies == set(study.POLICY_ORDER)
    text = (tmp_path / "results" / "SENSOR_ROBUSTNESS.md").read_text()
    assert "| ft300 | 4/8" in text and "gp-sign (floor): >= 97.5 % under every preset but ft300" \
        in text
    assert (tmp_path / "results" / "fig_sensor_robustness.png").stat().st_size > 10_000


def test_length_scales_are_found_in_the_kernel_tree() -> None:
    from sklearn.gaussian_process.kernels import RBF, WhiteKernel
    from sklearn.gaussian_process.kernels import ConstantKernel as C

    kernel = C(2.0) * RBF(np.arange(1.0, 7.0)) + WhiteKernel(0.1)
    assert study._length_scales(kernel).tolist() == [1, 2, 3, 4, 5, 6]
    assert study._length_scales(C(1.0) * RBF(3.0)).tolist() == [3.0] * 6
