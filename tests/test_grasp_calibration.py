"""The grasp calibrated across episodes (learners/policies/contact_filter/calibration.py):
the posterior it carries against its closed form, the prior it gives, and the policy learning a
fixed grasp (grasp-offset: 3 mm along x, 2° toward +y) from the episodes it inserts, while a
cell that re-grasps every episode is never calibrated; the far start the calibration is for;
and an evaluation that runs a calibrating policy in order whatever its workers.

What would make these fail: a calibration that is not the inserting particles' weighted
moments, a prior that draws outside its discs or scores a draw other than the Gaussian's
log density, a policy that carries the grasp across a re-grasp or from an episode that
failed, or one whose learned grasp misses the preset's by more than 0.5 mm or 0.5°
(measured on the test's two near starts: off by 0.06 mm and 0.02° after the first, 0.29 mm
and 0.10° after the second)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from learners.evaluation.evaluate import ProtocolConfig, protocol_episodes, run_episode
from learners.policies.contact_filter import ContactFilterModel, Prior
from learners.policies.contact_filter.calibration import (
    OFFSET_FLOOR_M,
    PRESENT_BOUNDS,
    TILT_FLOOR_RAD,
    GraspCalibration,
    calibrate_from_insertion,
)
from learners.policies.core import make_policy
from peg_env.config import build_config
from peg_env.env import PegInHoleEnv

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "results" / "contact_filter" / "model_nominal.json"


def _particles(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    x = np.zeros((n, 10))
    x[:, 4:6] = rng.normal([0.0, 0.035], 0.01, (n, 2))
    x[:, 6:8] = rng.normal([0.003, 0.0], 0.001, (n, 2))
    free = np.ones((n, 10), dtype=bool)
    free[:, 8:10] = False
    return x, free


def test_the_calibration_is_the_inserting_particles_weighted_moments() -> None:
    rng = np.random.default_rng(0)
    x, free = _particles(500, rng)
    free[:100, 4:6] = False  # a fifth without a grasp tilt
    x[:100, 4:6] = 0.0
    weights = rng.random(500)
    here = rng.random(500) < 0.6
    cal = calibrate_from_insertion(x, free, weights / weights.sum(), here)
    assert cal is not None
    w = weights * here
    w = w / w.sum()
    on = w * free[:, 4]
    mean_tilt = (on / on.sum()) @ x[:, 4:6]
    np.testing.assert_allclose(cal.mean[0:2], mean_tilt, rtol=1e-12)
    np.testing.assert_allclose(cal.mean[2:4], w @ x[:, 6:8], rtol=1e-12)
    std = np.sqrt(w @ (x[:, 6:8] - w @ x[:, 6:8]) ** 2)
    np.testing.assert_allclose(cal.std[2:4], np.maximum(std, OFFSET_FLOOR_M), rtol=1e-12)
    assert cal.present[0] == pytest.approx(float(w @ free[:, 4]))
    assert cal.present[1] == PRESENT_BOUNDS[1]  # every particle has an offset: bounded


def test_a_sure_calibration_is_floored_and_none_without_an_inserting_particle() -> None:
    x, free = _particles(50, np.random.default_rng(1))
    x[:, 4:8] = [0.0, 0.035, 0.003, 0.0]  # every particle agrees exactly
    cal = calibrate_from_insertion(x, free, np.full(50, 1 / 50), np.ones(50, dtype=bool))
    assert cal is not None
    np.testing.assert_array_equal(cal.std, [TILT_FLOOR_RAD, TILT_FLOOR_RAD,
                                            OFFSET_FLOOR_M, OFFSET_FLOOR_M])
    assert calibrate_from_insertion(x, free, np.full(50, 1 / 50),
                                    np.zeros(50, dtype=bool)) is None


def test_a_calibrated_prior_draws_the_calibration_and_scores_its_gaussian() -> None:
    config = build_config("grasp-offset")
    cal = GraspCalibration((0.5, 1.0), np.array([0.0, 0.02, 0.002, 0.0]),
                           np.array([0.003, 0.003, 3e-4, 3e-4]))
    prior = Prior.for_config(config)
    calibrated = replace(prior, grasp=cal)
    x, free = calibrated.sample(20000, np.random.default_rng(2))
    assert np.all(calibrated.inside(x))
    assert free[:, 4].mean() == pytest.approx(0.5, abs=0.02) and np.all(free[:, 6])
    np.testing.assert_allclose(x[free[:, 4], 4:6].mean(axis=0), cal.mean[0:2], atol=2e-4)
    np.testing.assert_allclose(x[:, 6:8].std(axis=0), cal.std[2:4], rtol=0.05)
    assert np.all(x[:, 9] == 0.0)
    # the log density: the hole tilt's flat term plus the Gaussian's, on the present groups
    tilt = np.hypot(x[:5, 4], x[:5, 5])
    flat = (Prior.log_density(prior, x[:5], free[:5]) + np.log(np.hypot(x[:5, 6], x[:5, 7]))
            + np.where(free[:5, 4], np.log(np.maximum(tilt, 1e-12)), 0.0))
    z = np.where(free[:5, 4:8], (x[:5, 4:8] - cal.mean) / cal.std, 0.0)
    np.testing.assert_allclose(calibrated.log_density(x[:5], free[:5]),
                               flat - 0.5 * (z ** 2).sum(axis=1), rtol=1e-9)


def _episodes(config_name: str, count: int) -> list[tuple[int, dict]]:
    plan = protocol_episodes("known-location", 200, 0, ProtocolConfig())
    config = build_config(config_name, mode="hover", observe_pose=True, tilt_action=True)
    env = PegInHoleEnv(config)
    near = []
    for seed, options in plan:  # near starts: the shortest episodes
        _, info = env.reset(seed=seed, options=options or None)
        if np.hypot(*info["offset"]) < 0.006:
            near.append((seed, options))
        if len(near) == count:
            return near
    raise AssertionError("too few near starts")


def _calibrated_run(config_name: str, count: int) -> tuple[object, list]:
    config = build_config(config_name, mode="hover", observe_pose=True, tilt_action=True)
    policy = make_policy("contact-filter-calibrated", ContactFilterModel.load(MODEL), config)
    env = PegInHoleEnv(config)
    records = [run_episode(env, policy, "known-location", k, seed, options)
               for k, (seed, options) in enumerate(_episodes(config_name, count))]
    return policy, records


def test_the_policy_learns_a_fixed_grasp_from_the_episodes_it_inserts() -> None:
    config = build_config("grasp-offset", mode="hover", observe_pose=True, tilt_action=True)
    fresh = make_policy("contact-filter-calibrated", ContactFilterModel.load(MODEL), config)
    assert fresh.calibrate_grasp and fresh.calibration is None
    fresh.end_episode(False)  # nothing read yet, nothing inserted: nothing learned
    assert fresh.calibration is None
    policy, records = _calibrated_run("grasp-offset", 2)
    assert all(r.success for r in records)
    cal = policy.calibration
    assert cal is not None and policy.calibrated_episodes == 2
    assert np.hypot(*(cal.mean[2:4] - [0.003, 0.0])) < 5e-4
    assert np.hypot(*(cal.mean[0:2] - [0.0, np.radians(2.0)])) < np.radians(0.5)
    policy.end_episode(False)  # a miss leaves it
    assert policy.calibration is cal
    policy.reset()
    assert policy.filter.prior.grasp is cal
    # deterministic: the same episodes again give the same calibration, bit for bit
    again, repeated = _calibrated_run("grasp-offset", 2)
    assert [r.probes for r in repeated] == [r.probes for r in records]
    np.testing.assert_array_equal(again.calibration.mean, cal.mean)
    np.testing.assert_array_equal(again.calibration.std, cal.std)


def test_a_cell_that_regrasps_every_episode_is_never_calibrated() -> None:
    policy, _ = _calibrated_run("grasp-random", 1)
    assert not policy.calibrate_grasp and policy.calibration is None
    assert policy.filter.prior.grasp is None


def test_an_evaluation_runs_a_calibrating_policy_in_order_whatever_the_workers(
        tmp_path: Path) -> None:
    """Sharded over workers, each would calibrate on its own share and the records would
    depend on the worker count; in order in one process they do not."""
    from learners.evaluation.evaluate import evaluate_policies

    config = build_config("grasp-offset", mode="hover")
    runs = [evaluate_policies(config, ["contact-filter-calibrated"], episodes=3,
                              model_path=MODEL, workers=workers, results=tmp_path / str(workers))
            for workers in (1, 2)]
    one, two = ([(r.success, r.probes, r.episode_time_s) for r in run.records] for run in runs)
    assert one == two


def test_a_calibrated_grasp_keeps_a_far_start_from_diverging() -> None:
    """Grasp-offset's episode 123 of the table's 200 (|o| = 12.6 mm), a first-move divergence
    of the chord policy: from the randomized prior over the grasp this policy diverges on its
    first move too (measured: 1 probe); with the grasp calibrated at the preset's (3 mm along
    x, 2° toward +y, spread at the floors) it inserts (measured: 5 probes; episodes 68 and 168
    alike, 3 and 5)."""
    config = build_config("grasp-offset", mode="hover", observe_pose=True, tilt_action=True)
    model = ContactFilterModel.load(MODEL)
    env = PegInHoleEnv(config)
    seed, options = protocol_episodes("known-location", 200, 0, ProtocolConfig())[123]
    preset = GraspCalibration((PRESENT_BOUNDS[1], PRESENT_BOUNDS[1]),
                              np.array([0.0, np.radians(2.0), 0.003, 0.0]),
                              np.array([TILT_FLOOR_RAD] * 2 + [OFFSET_FLOOR_M] * 2))
    outcomes = []
    for calibration in (None, preset):
        policy = make_policy("contact-filter-calibrated", model, config)
        policy.calibration = calibration
        outcomes.append(run_episode(env, policy, "known-location", 123, seed, options))
    assert np.hypot(*outcomes[0].initial_offset_m) > 0.012
    assert outcomes[0].failure == "diverged" and outcomes[0].probes == 1
    assert outcomes[1].success
