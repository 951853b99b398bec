"""The pure control laws against their closed forms, without MuJoCo."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from peg_env.controllers import GeneralizedAccommodationController, StiffnessFollower

DT = 1.0 / 280.0
K_S = 2000.0  # N/m, the paper's K_z


def _blocked_force(law, velocity: float, ticks: int) -> np.ndarray:
    """Peg blocked at x = 0 by a rigid obstacle below, reference descending at `velocity`."""
    law.reset([0.0])
    forces = np.zeros(ticks)
    force = np.zeros(1)
    for k in range(ticks):
        commanded = law.update([-velocity * DT], force)
        force = np.maximum(K_S * (0.0 - commanded), 0.0)  # f = K_s (x - x_c), contact only
        forces[k] = force[0]
    return forces


@pytest.mark.parametrize(("v", "gamma", "k_a"), list(itertools.product(
    [0.005, 0.02, 0.05], [0.3, 0.5, 0.65], [1e-3, 2e-3, 5e-3])))
def test_gac_steady_force_matches_closed_form(v: float, gamma: float, k_a: float) -> None:
    law = GeneralizedAccommodationController(gamma, [k_a], DT)
    forces = _blocked_force(law, v, ticks=20000)
    expected = v * (1 - gamma) / k_a
    assert forces[-1] == pytest.approx(expected, rel=1e-6)
    assert law.steady_state_force([-v])[0] == pytest.approx(expected)


def test_stiffness_follower_force_keeps_growing() -> None:
    forces = _blocked_force(StiffnessFollower(), 0.02, ticks=2000)
    assert np.all(np.diff(forces[forces > 0]) > 0)
    assert forces[-1] == pytest.approx(K_S * 0.02 * DT * 2000, rel=1e-6)


def test_gac_is_a_follower_in_free_space() -> None:
    law = GeneralizedAccommodationController(0.5, [1e-3], DT)
    law.reset([0.1])
    for _ in range(100):
        commanded = law.update([-1e-4], [0.0])
    assert commanded[0] == pytest.approx(0.1 - 1e-2)


@pytest.mark.parametrize("gamma", [0.0, 1.0, -0.2, 1.5])
def test_gac_rejects_gamma_outside_open_unit_interval(gamma: float) -> None:
    with pytest.raises(ValueError, match="gamma"):
        GeneralizedAccommodationController(gamma, [1e-3], DT)


def test_gac_rejects_negative_gain() -> None:
    with pytest.raises(ValueError, match="gain"):
        GeneralizedAccommodationController(0.5, [-1e-3], DT)
