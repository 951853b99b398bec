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
