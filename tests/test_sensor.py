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


# -- the sensor's own sample rate (issue 21): a held sample, seen by the faster control loop ----

def _held_reads(rate_hz: float, raw: np.ndarray, ticks: int) -> np.ndarray:
    """Read `raw[i]` at control tick i (280 Hz) through a sensor sampling at `rate_hz`."""
    sensor = WrenchSensor(0.0, 0.0, 0.0, DT, sample_rate_hz=rate_hz)
    sensor.tare(np.zeros(6), time_s=0.0)
    rng = np.random.default_rng(0)
    return np.array([sensor.read(raw[i], rng, time_s=i * DT) for i in range(ticks)])


def test_held_sample_changes_only_at_the_sensor_instants() -> None:
    """A ramp (a new value every tick) read at 280 Hz through a 100 Hz sensor: the reading
    changes exactly at the first tick at or after each instant k/100 s, so 1 s of reads holds
    100 distinct values, and each held value is the ramp at that tick."""
    ticks = 280
    raw = -np.outer(np.arange(ticks, dtype=float), np.ones(6))  # reading i: +i
    reads = _held_reads(100.0, raw, ticks)[:, 0]
    expected_ticks = [math.ceil(k * 2.8 - 1e-9) for k in range(100)]  # first tick >= k/100 s
    changes = [0] + [i for i in range(1, ticks) if reads[i] != reads[i - 1]]
    assert changes == expected_ticks
    assert len(np.unique(reads)) == 100
    assert np.array_equal(reads[expected_ticks], np.array(expected_ticks, dtype=float))


def test_held_step_is_seen_at_the_next_sample_instant() -> None:
    """A step at tick 10 (t = 35.7 ms) is first read at the first sample instant after it,
    40 ms (0.04 s × 280 Hz = 11.2: tick 12), and held constant after."""
    ticks = 56
    raw = np.zeros((ticks, 6))
    raw[10:, 2] = -1.0
    fz = _held_reads(100.0, raw, ticks)[:, 2]
    assert np.all(fz[:12] == 0.0) and np.all(fz[12:] == 1.0)


def test_zero_rate_reads_a_fresh_sample_every_tick_as_before() -> None:
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    old = WrenchSensor(0.1, 0.005, 0.0, DT)
    new = WrenchSensor(0.1, 0.005, 0.0, DT, sample_rate_hz=0.0)
    for i in range(50):
        raw = np.full(6, float(i))
        assert np.array_equal(old.read(raw, rng_a), new.read(raw, rng_b, time_s=i * DT))


def test_held_sensor_draws_noise_once_per_sample() -> None:
    """Noise is drawn per sensor sample: a held reading repeats the same noisy value, so 1 s
    at 100 Hz draws 100 noise vectors, not 280."""
    sensor = WrenchSensor(0.1, 0.005, 0.0, DT, sample_rate_hz=100.0)
    sensor.tare(np.zeros(6))
    rng = np.random.default_rng(5)
    reads = np.array([sensor.read(np.zeros(6), rng, time_s=i * DT) for i in range(280)])
    assert len(np.unique(reads[:, 0])) == 100
    reference = np.random.default_rng(5)
    reference.normal(0.0, 1.0, (100, 6))
    assert rng.normal() == reference.normal()


def test_per_axis_noise_overrides_fz_and_mz_only() -> None:
    from peg_env.config import build_config

    s = build_config(force_noise_std_n=0.035, fz_noise_std_n=0.15, torque_noise_std_nm=0.002,
                     mz_noise_std_nm=0.001).sensor
    assert s.noise_std() == (0.035, 0.035, 0.15, 0.002, 0.002, 0.001)
    assert build_config(force_noise_std_n=0.1).sensor.noise_std()[2] == 0.1


def test_sample_rate_above_the_control_rate_is_refused() -> None:
    from peg_env.config import ConfigError, build_config

    with pytest.raises(ConfigError, match="sensor.sample_rate_hz"):
        build_config(sample_rate_hz=1000.0)


# Observations of PegInHoleEnv("real-sensor", mode="hover") as it was: reset(seed=7), then
# steps (0, 0) and (0.002, -0.001), recorded at git 1b1703a (before the sample rate and the
# per-axis noise existed) with obs.tolist(): noise, drift and quantisation all on, so the new
# sensor keys at their defaults must leave every draw and every rounding as it was.
REAL_SENSOR_BEFORE_ISSUE_21 = [
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0010000000474974513],
    [-0.0014880952658131719, -0.0074404762126505375, 4.971726417541504, 0.012380952015519142,
     -0.00223809527233243, -0.0001428571413271129],
    [0.010416666977107525, 0.0029761905316263437, 4.967261791229248, 0.011119047179818153,
     -0.005642856936901808, -9.523809421807528e-05]]


# The real-sensor preset's figures at 1b1703a (assumed Mini45-class values; issue 21 made the
# preset the FT 300's public figures) and the contact margin then (issue 21: 5 µm).
REAL_SENSOR_AT_1B1703A = dict(
    force_noise_std_n=0.03, torque_noise_std_nm=0.0005, force_drift_n_per_sqrt_s=0.005,
    torque_drift_nm_per_sqrt_s=0.0001, force_resolution_n=0.0625, torque_resolution_nm=0.001,
    pose_repeatability_m=0.00003, contact__margin_m=0.0)


def test_real_sensor_figures_are_bit_identical_to_before_the_new_keys() -> None:
    from peg_env.env import PegInHoleEnv

    env = PegInHoleEnv(mode="hover", **REAL_SENSOR_AT_1B1703A)
    got = [env.reset(seed=7)[0]]
    for action in [(0.0, 0.0), (0.002, -0.001)]:
        got.append(env.step(action)[0])
    for g, e in zip(got, REAL_SENSOR_BEFORE_ISSUE_21, strict=True):
        np.testing.assert_array_equal(g, np.array(e, dtype=np.float32))
