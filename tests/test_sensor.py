"""Sensor model: tare sign convention, seeded noise, low-pass step response."""

from __future__ import annotations

import math

import numpy as np
import pytest

from peg_env.sensor import WrenchSensor

DT = 1.0 / 280.0


def test_tare_removes_bias_and_reports_environment_push() -> None:
    sensor = WrenchSensor(0.0, 0.0, 0.0, DT)
    weight = np.array([0.0, 0.0, 0.981, 0.0, 0.0, 0.0])
    sensor.tare(weight)
    rng = np.random.default_rng(0)
    assert np.allclose(sensor.read(weight, rng), 0.0)
    # the flange now carries 5 N less of the peg: the surface pushes the peg up by 5 N
    pushed = weight - np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0])
    assert sensor.read(pushed, rng)[2] == pytest.approx(5.0)


def test_noise_is_seeded_and_has_configured_scale() -> None:
    def samples(seed: int) -> np.ndarray:
        sensor = WrenchSensor(0.2, 0.01, 0.0, DT)
        rng = np.random.default_rng(seed)
        return np.array([sensor.read(np.zeros(6), rng) for _ in range(4000)])

    a, b = samples(1), samples(1)
    assert np.array_equal(a, b)
    std = a.std(axis=0)
    assert std[:3] == pytest.approx([0.2] * 3, rel=0.06)
    assert std[3:] == pytest.approx([0.01] * 3, rel=0.06)


def test_lowpass_step_response_is_first_order() -> None:
    cutoff = 10.0
    sensor = WrenchSensor(0.0, 0.0, cutoff, DT)
    rng = np.random.default_rng(0)
    step = -np.ones(6)  # raw reading falls by 1: the environment pushes by +1
    ticks = round(1.0 / (2 * math.pi * cutoff) / DT)  # about one time constant
    for _ in range(ticks):
        y = sensor.read(step, rng)
    assert y[0] == pytest.approx(1 - math.exp(-ticks * DT * 2 * math.pi * cutoff), rel=1e-9)
    assert 0.55 < y[0] < 0.72


def test_bias_drift_is_a_random_walk_at_the_configured_rate_from_the_tare() -> None:
    """Variance of the drift after k samples = rate² k dt (linear in time), per component; the
    tare zeroes the drift present then, not what follows."""
    rate_f, rate_t, trials, samples = 0.02, 0.001, 1500, 100
    sensor = WrenchSensor(0.0, 0.0, 0.0, DT, force_drift_n_per_sqrt_s=rate_f,
                          torque_drift_nm_per_sqrt_s=rate_t)
    rng = np.random.default_rng(4)
    walks = np.empty((trials, samples, 6))
    for i in range(trials):
        sensor.tare(np.zeros(6))
        for k in range(samples):
            walks[i, k] = sensor.read(np.zeros(6), rng)
    rate = np.array([rate_f] * 3 + [rate_t] * 3)
    for k in (25, 50, 100):
        expected = rate**2 * k * DT
        assert walks[:, k - 1].var(axis=0) == pytest.approx(expected, rel=0.12)
    assert np.abs(walks.mean(axis=0)[-1] / (rate * np.sqrt(samples * DT))).max() < 0.12


def test_quantisation_error_is_uniform_within_half_a_step() -> None:
    from scipy import stats

    res_f, res_t = 0.0625, 0.001
    sensor = WrenchSensor(0.0, 0.0, 0.0, DT, force_resolution_n=res_f, torque_resolution_nm=res_t)
    rng = np.random.default_rng(5)
    truth = rng.uniform(-3.0, 3.0, (5000, 6)) * np.array([1, 1, 1, 0.05, 0.05, 0.05])
    sensor.tare(np.zeros(6))
    read = np.array([sensor.read(-x, rng) for x in truth])  # raw = -(environment push)
    res = np.array([res_f] * 3 + [res_t] * 3)
    error = (read - truth) / res
    assert np.all(np.abs(error) <= 0.5 + 1e-9)
    assert np.allclose(np.round(read / res), read / res, atol=1e-9)  # multiples of the step
    for j in range(6):
        assert stats.kstest(error[:, j], "uniform", args=(-0.5, 1.0)).pvalue > 0.01
    assert error.var(axis=0) == pytest.approx([1 / 12] * 6, rel=0.06)


def test_noise_drift_and_quantisation_are_seeded() -> None:
    def run(seed: int) -> np.ndarray:
        sensor = WrenchSensor(0.03, 0.0005, 0.0, DT, 0.005, 0.0001, 0.0625, 0.001)
        rng = np.random.default_rng(seed)
        sensor.tare(np.zeros(6))
        return np.array([sensor.read(np.full(6, -1.0), rng) for _ in range(500)])

    np.testing.assert_array_equal(run(9), run(9))
    assert not np.array_equal(run(9), run(10))
