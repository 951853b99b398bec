"""Tests for peg_env.dmp: reproduction, goal generalisation, degenerate goals, cross-check.

pih's DMP ("robust") is tested next to the two reference formulations of tests/dmp_reference.py
("ijspeert", the classic baseline, and "movement_primitives", the package cross-check).
"""

from __future__ import annotations

import numpy as np
import pytest
from dmp_reference import FORMULATIONS, MovementPrimitivesDMP

from peg_env.demonstration import make_joystick_demonstration
from peg_env.dmp import DMP, motion_extent, shape_error

START = np.array([0.40, 0.10, 0.30])
GOAL = np.array([0.55, 0.05, 0.15])
GOAL_TOL = 1e-4  # 0.1 mm


@pytest.fixture(scope="module")
def demo():
    return make_joystick_demonstration(START, GOAL, duration_s=3.0, rate_hz=100.0, seed=1)


@pytest.fixture(scope="module")
def fitted(demo):
    return {f: cls().fit(demo.t, demo.positions) for f, cls in FORMULATIONS.items()}


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def _flat_baseline(demo, x0, g) -> tuple[np.ndarray, float]:
    """The new chord traversed with the demo's timing but with no bow at all."""
    chord = demo.goal - demo.start
    s = (demo.positions - demo.start) @ chord / (chord @ chord)
    flat = x0 + np.outer(s, g - x0)
    return flat, shape_error(demo.t, demo.positions, demo.t, flat)


@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_reproduces_demonstration(demo, fitted, formulation):
    t, x = fitted[formulation].rollout(dt=float(demo.t[1] - demo.t[0]))
    assert t.shape == demo.t.shape
    np.testing.assert_allclose(t, demo.t, atol=1e-9)
    rel = _rmse(x, demo.positions) / motion_extent(demo.positions)
    assert rel < 0.01, f"{formulation}: reproduction RMSE {rel:.2%} of extent"
    assert np.linalg.norm(x[-1] - demo.goal) < GOAL_TOL


@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_new_goal_is_reached(demo, fitted, formulation):
    x0 = START + [0.01, -0.02, 0.005]
    g = GOAL + [0.03, -0.04, 0.01]
    _, x = fitted[formulation].rollout(x0, g)
    np.testing.assert_allclose(x[0], x0)
    assert np.linalg.norm(x[-1] - g) < GOAL_TOL


def test_new_goal_keeps_shape(demo, fitted):
    x0 = START + [0.01, -0.02, 0.005]
    g = GOAL + [0.03, -0.04, 0.01]
    _, flat_err = _flat_baseline(demo, x0, g)
    t, x = fitted["robust"].rollout(x0, g)
    assert shape_error(demo.t, demo.positions, t, x) < 0.01
    t, x = fitted["ijspeert"].rollout(x0, g)
    # Same-sign goal change: the affine scaling only stretches the bow moderately.
    assert shape_error(demo.t, demo.positions, t, x) < 0.5 * flat_err


def test_shape_error_metric(demo):
    x = demo.positions
    assert shape_error(demo.t, x, demo.t, x) < 1e-12
    shift = np.array([0.1, -0.2, 0.05])
    assert shape_error(demo.t, x, demo.t, x + shift) < 1e-12
    # Resampling the same motion at another rate is not a shape change.
    t2 = np.linspace(0.0, 6.0, 1201)
    x2 = np.column_stack([np.interp(t2 / 2.0, demo.t, x[:, d]) for d in range(3)])
    assert shape_error(demo.t, x, t2, x2) < 1e-3
    flat, flat_err = _flat_baseline(demo, demo.start, demo.goal)
    bow = x - flat
    mirrored = flat - bow
    assert flat_err > 0.05  # the demo really bows
    assert shape_error(demo.t, x, demo.t, mirrored) == pytest.approx(2 * flat_err, rel=1e-9)


@pytest.mark.parametrize("formulation", ["robust", "ijspeert"])
def test_goal_level_with_start_on_one_axis(demo, fitted, formulation):
    x0 = START.copy()
    g = np.array([GOAL[0], START[1], GOAL[2]])  # g - x0 == 0 on y
    _, x = fitted[formulation].rollout(x0, g)
    assert np.all(np.isfinite(x))
    assert np.max(np.abs(x - x0)) < 2 * motion_extent(demo.positions)
    assert np.linalg.norm(x[-1] - g) < GOAL_TOL


def test_opposite_side_goal_is_not_mirrored(demo, fitted):
    x0 = START.copy()
    g = np.array([START[0] - 0.10, GOAL[1], GOAL[2]])  # x now moves the other way
    _, flat_err = _flat_baseline(demo, x0, g)
    t, x = fitted["robust"].rollout(x0, g)
    robust_err = shape_error(demo.t, demo.positions, t, x)
    assert np.linalg.norm(x[-1] - g) < GOAL_TOL
    assert robust_err < 0.01
    # The classic (g - x0) scaling mirrors the x-part of the bow: clearly worse, as it should.
    t, x = fitted["ijspeert"].rollout(x0, g)
    assert shape_error(demo.t, demo.positions, t, x) > max(5 * robust_err, 0.5 * flat_err)


def _level_demo() -> tuple[np.ndarray, np.ndarray]:
    """Demo that bows in y but starts and ends at the same y (zero amplitude on y)."""
    t = np.linspace(0.0, 2.0, 201)
    s = t / t[-1]
    p = s**3 * (10 - 15 * s + 6 * s**2)
    x = np.column_stack([0.4 + 0.1 * p, 0.1 + 0.03 * np.sin(np.pi * p), 0.3 - 0.1 * p])
    return t, x


@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_demo_with_zero_amplitude_axis(formulation):
    t, x = _level_demo()
    dmp = FORMULATIONS[formulation]().fit(t, x)
    assert np.all(np.isfinite(dmp.weights_))
    if formulation == "ijspeert":
        np.testing.assert_array_equal(dmp.guarded_axes_, [False, True, False])
    _, xr = dmp.rollout()
    assert _rmse(xr, x) / motion_extent(x) < 0.01
    g = x[-1] + [0.0, 0.02, 0.0]
    _, xr = dmp.rollout(x[0], g)
    assert np.all(np.isfinite(xr))
    assert np.linalg.norm(xr[-1] - g) < GOAL_TOL


@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_translation_invariance(fitted, formulation):
    dmp = fitted[formulation]
    x0, g = START + [0.0, 0.01, 0.0], GOAL + [0.02, 0.0, -0.01]
    shift = np.array([-0.3, 0.25, 0.12])
    _, a = dmp.rollout(x0, g)
    _, b = dmp.rollout(x0 + shift, g + shift)
    np.testing.assert_allclose(b - shift, a, atol=1e-9)


def test_temporal_scaling(demo, fitted):
    dmp = fitted["robust"]
    t1, a = dmp.rollout(dt=0.01)
    t2, b = dmp.rollout(duration=2 * demo.duration, dt=0.01)
    assert t2[-1] == pytest.approx(2 * demo.duration)
    np.testing.assert_allclose(b[::2], a, atol=1e-6)


def test_rollout_states_are_consistent(fitted):
    traj = fitted["robust"].rollout_states(dt=0.002)
    np.testing.assert_allclose(traj.xd[0], 0.0)
    vel = np.gradient(traj.x, traj.t, axis=0)
    assert np.max(np.abs(vel[1:-1] - traj.xd[1:-1])) < 1e-3 * np.max(np.abs(traj.xd))
    acc = np.gradient(traj.xd, traj.t, axis=0)
    assert np.max(np.abs(acc[1:-1] - traj.xdd[1:-1])) < 1e-2 * np.max(np.abs(traj.xdd))


def test_cross_check_movement_primitives(demo):
    """DMPBase with the package's conventions equals the package's DMP with its Euler step.

    Matched: basis centres/widths (1e-12), weights (relative 1e-8), and rollouts to the
    original and to a new start/goal (1e-9 m; observed ~1e-13 m).  Their default RK4 step
    evaluates the forcing term one step early, so only the Euler step is comparable.
    """
    mp = pytest.importorskip("movement_primitives.dmp")
    for n_basis in (10, 25):
        ref = mp.DMP(
            n_dims=3, execution_time=demo.duration, dt=0.01, n_weights_per_dim=n_basis,
            int_dt=0.001,
        )
        ref.imitate(demo.t, demo.positions)
        ours = MovementPrimitivesDMP(n_basis=n_basis)
        ours.fit(demo.t, demo.positions)
        np.testing.assert_allclose(ours.centers_, ref.forcing_term.centers, rtol=1e-12)
        np.testing.assert_allclose(ours.widths_, ref.forcing_term.widths, rtol=1e-12)
        w_ref = ref.forcing_term.weights_
        assert np.max(np.abs(ours.weights_ - w_ref)) < 1e-8 * np.max(np.abs(w_ref))
        new = (START + [0.01, 0.02, -0.01], GOAL + [0.03, -0.04, 0.01])
        for x0, g in ((demo.start, demo.goal), new):
            ref.configure(start_y=np.array(x0, float), goal_y=np.array(g, float))
            t_ref, x_ref = ref.open_loop(step_function="euler")
            t, x = ours.rollout(x0, g, dt=0.01)
            n = min(len(t), len(t_ref))
            assert n >= len(t) - 1
            np.testing.assert_allclose(t[:n], t_ref[:n], atol=1e-9)
            np.testing.assert_allclose(x[:n], x_ref[:n], rtol=0, atol=1e-9)


def test_bad_inputs_are_rejected(demo):
    t, x = demo.t, demo.positions
    dmp = DMP()
    with pytest.raises(ValueError, match="not fitted"):
        dmp.rollout(START, GOAL)
    bad_t = t.copy()
    bad_t[5] = bad_t[4]
    with pytest.raises(ValueError, match="strictly increasing"):
        dmp.fit(bad_t, x)
    bad_x = x.copy()
    bad_x[7, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        dmp.fit(t, bad_x)
    with pytest.raises(ValueError, match="shape mismatch"):
        dmp.fit(t, x[:-1])
    with pytest.raises(ValueError, match="too few samples"):
        dmp.fit(t[:5], x[:5])
    with pytest.raises(ValueError, match="gate"):
        DMP(gate="classic").fit(t, x)
    dmp.fit(t, x)
    with pytest.raises(ValueError, match="goal must have 3"):
        dmp.rollout(START, GOAL[:2])
    with pytest.raises(ValueError, match="x0 contains NaN"):
        dmp.rollout([np.nan, 0, 0], GOAL)
    with pytest.raises(ValueError, match="duration"):
        dmp.rollout(START, GOAL, duration=0.0)
