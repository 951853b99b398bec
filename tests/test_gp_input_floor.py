"""The GP's input floor (issue 21): a component the training set holds constant must not decide
what the model predicts on a sensor that does not hold it constant."""

from __future__ import annotations

import numpy as np
import pytest

from learners.models import model_io
from learners.models.gp import DEFAULT_INPUT_FLOOR, MisalignmentModel

R = 0.01  # [m] max |d_i|
FAST = {"n_restarts_optimizer": 0, "random_state": 0}
FT300_NOISE = np.array([0.1, 0.1, 0.1, 0.005, 0.005, 0.005])  # [N, N·m] 1σ per sample
FT300_STEP = np.array([0.01, 0.01, 0.01, 0.001, 0.001, 0.001])  # [N, N·m] transport step


def simulated_wrench(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free probes as the simulator gives them: the GAC holds Fz at 5 N to micro-newtons,
    Mz is zero, the tilting moments and a weak lateral force carry the offset."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(-R, R, size=(n, 2))
    dx, dy = d[:, 0] / R, d[:, 1] / R
    fx, fy = -0.3 * np.tanh(1.5 * dx), -0.3 * np.tanh(1.5 * dy)
    fz = -5.0 + 2e-6 * rng.standard_normal(n)
    mx, my = 0.02 * np.tanh(1.8 * dy), -0.02 * np.tanh(1.8 * dx)
    mz = 1e-7 * rng.standard_normal(n)
    return np.column_stack([fx, fy, fz, mx, my, mz]), d


@pytest.fixture(scope="module")
def train() -> tuple[np.ndarray, np.ndarray]:
    return simulated_wrench(150, seed=1)


@pytest.fixture(scope="module")
def test_set() -> tuple[np.ndarray, np.ndarray]:
    return simulated_wrench(200, seed=2)


@pytest.fixture(scope="module")
def floored(train) -> MisalignmentModel:
    return MisalignmentModel(input_floor=DEFAULT_INPUT_FLOOR, **FAST).fit(*train)


@pytest.fixture(scope="module")
def legacy(train) -> MisalignmentModel:
    return MisalignmentModel(input_floor=None, **FAST).fit(*train)


def with_sensor_on(W: np.ndarray, columns: list[int], seed: int = 3) -> np.ndarray:
    """W with the FT 300's noise and transport step applied to `columns` only."""
    rng = np.random.default_rng(seed)
    noisy = W.copy()
    noisy[:, columns] += FT300_NOISE[columns] * rng.standard_normal((len(W), len(columns)))
    noisy[:, columns] = np.round(noisy[:, columns] / FT300_STEP[columns]) * FT300_STEP[columns]
    return noisy


def sign_accuracy(model: MisalignmentModel, W: np.ndarray, D: np.ndarray) -> float:
    return float(np.mean(model.predict_sign(W) == np.sign(D)))


def test_constant_components_are_left_out(floored) -> None:
    assert floored.input_floor == DEFAULT_INPUT_FLOOR
    assert floored.active_inputs_.tolist() == [True, True, False, True, True, False]
    floor = np.array([0.01] * 3 + [0.001] * 3)
    assert np.all(floored.x_scale_ >= floor)


def test_sensor_noise_on_unused_inputs_barely_moves_predictions(floored, test_set) -> None:
    W, D = test_set
    noisy = with_sensor_on(W, [2, 5])  # Fz and Mz: the components the simulator holds constant
    moved = np.abs(floored.predict_offset(noisy) - floored.predict_offset(W)).max()
    assert moved < 1e-12  # left out: not read at all
    assert sign_accuracy(floored, noisy, D) == sign_accuracy(floored, W, D) > 0.95


def test_the_old_scaling_falls_back_to_the_prior_on_the_same_noise(legacy, train, test_set
                                                                   ) -> None:
    """What the floor fixes, measured on the same inputs: the std-scaled model reads a noisy Fz
    as thousands of scales away and predicts the prior: one value, whatever the offset."""
    W, D = test_set
    assert sign_accuracy(legacy, W, D) > 0.95
    noisy = with_sensor_on(W, [2, 5])
    prior = train[1].mean(axis=0)  # normalize_y: the prior mean is the training mean
    at_prior = np.all(np.abs(legacy.predict_offset(noisy) - prior) < 1e-6, axis=1)
    assert at_prior.mean() > 0.8  # the rest: Fz rounded onto -5.00 N, next to the training set
    assert sign_accuracy(legacy, noisy, D) < 0.7


def test_sensor_noise_on_used_inputs_degrades_gracefully(floored, test_set) -> None:
    """Noise on every component: the model keeps reading the moments (their signal is 4x the
    FT 300's noise), so the signs stay far above chance."""
    W, D = test_set
    assert sign_accuracy(floored, with_sensor_on(W, list(range(6))), D) > 0.8


def test_floor_survives_save_and_load(floored, test_set, tmp_path) -> None:
    W, _ = test_set
    path = floored.save(tmp_path / "model.npz")
    loaded = MisalignmentModel.load(path)
    assert loaded.input_floor == DEFAULT_INPUT_FLOOR
    assert loaded.active_inputs_.tolist() == floored.active_inputs_.tolist()
    assert np.array_equal(loaded.predict_offset(W), floored.predict_offset(W))
    with np.load(path) as z:
        assert z["active_inputs"].tolist() == [1, 1, 0, 1, 1, 0]


def test_files_without_the_floor_load_with_the_old_scaling(legacy, test_set, tmp_path) -> None:
    """A file saved before the floor existed: no input_floor parameter, no active_inputs key."""
    W, _ = test_set
    path = legacy.save(tmp_path / "old.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "active_inputs"}
    params = model_io.json.loads(str(arrays["params_json"]))
    del params["input_floor"]
    arrays["params_json"] = np.array(model_io.json.dumps(params, sort_keys=True))
    np.savez(tmp_path / "older.npz", **arrays)
    loaded = MisalignmentModel.load(tmp_path / "older.npz")
    assert loaded.input_floor is None and loaded.active_inputs_.all()
    assert np.array_equal(loaded.predict_offset(W), legacy.predict_offset(W))


@pytest.mark.parametrize("bad", [(0.0, 0.001), (0.01,), (-1.0, 0.001), (np.nan, 0.001), "x"])
def test_bad_floor_is_refused(train, bad) -> None:
    with pytest.raises(ValueError, match="input_floor"):
        MisalignmentModel(input_floor=bad, **FAST).fit(*train)


def test_a_training_set_below_the_floor_is_refused(train) -> None:
    W, D = train
    with pytest.raises(ValueError, match="nothing a sensor could resolve"):
        MisalignmentModel(input_floor=(10.0, 10.0), **FAST).fit(W, D)


def test_the_default_is_the_sensor_floor() -> None:
    """Every recipe that does not say otherwise (train, sweep, variants) fits with the floor."""
    assert MisalignmentModel().input_floor == DEFAULT_INPUT_FLOOR
