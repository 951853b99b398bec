"""Tests for learners.models.gp.MisalignmentModel on a small synthetic wrench-vs-offset map,
and for its file format in learners.models.model_io."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from learners.models import model_io
from learners.models.gp import (
    SCHEMA_VERSION,
    ConfigHashMismatchError,
    MisalignmentModel,
    ModelFileError,
)

R = 0.01  # max |d_i| (m)


def make_synthetic(n: int, seed: int = 0, noise: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Quasi-static wrench of a peg pressed (Fz ~ -10 N) onto the hole rim at offset d.

    The contact centroid moves against the offset, so the tilting moments are odd, saturating
    functions of the offset (Mx from dy, My from dx) with a weak cross-coupling; the chamfer pushes
    the peg back (Fx, Fy). Mz is pure noise and Fz barely informative, as with a real F/T sensor.
    """
    rng = np.random.default_rng(seed)
    d = rng.uniform(-R, R, size=(n, 2))
    dx, dy = d[:, 0] / R, d[:, 1] / R
    f0 = 10.0 + 0.3 * rng.standard_normal(n)
    fx = -2.0 * np.tanh(1.5 * dx) * (1.0 + 0.2 * dy**2)
    fy = -2.0 * np.tanh(1.5 * dy) * (1.0 + 0.2 * dx**2)
    fz = -f0 + 0.5 * (dx**2 + dy**2)
    mx = 0.08 * f0 / 10.0 * np.tanh(1.8 * dy) * (1.0 + 0.3 * dx**2)
    my = -0.08 * f0 / 10.0 * np.tanh(1.8 * dx) * (1.0 + 0.3 * dy**2)
    mz = 0.002 * dx * dy
    w = np.column_stack([fx, fy, fz, mx, my, mz])
    sigma = noise * np.array([0.08, 0.08, 0.1, 0.003, 0.003, 0.002])
    return w + sigma * rng.standard_normal(w.shape), d


N_TRAIN = 120
FAST = {"n_restarts_optimizer": 0, "random_state": 0}


@pytest.fixture(scope="module")
def data() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    W, D = make_synthetic(N_TRAIN, seed=1)
    Wt, Dt = make_synthetic(300, seed=2)
    return W, D, Wt, Dt


@pytest.fixture(scope="module")
def model(data) -> MisalignmentModel:
    W, D, _, _ = data
    import warnings

    from sklearn.exceptions import ConvergenceWarning

    with warnings.catch_warnings():
        # fit() re-emits only unexplained ConvergenceWarnings: there must be none here.
        warnings.simplefilter("error", ConvergenceWarning)
        return MisalignmentModel(**FAST).fit(W, D)


@pytest.fixture(scope="module")
def saved(model, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("gp") / "model.npz"
    model.save(path, {"config_hash": "abc123", "dataset": {"n": N_TRAIN}, "rmse": np.float64(1.0)})
    return path


def test_shapes_and_ranges(model, data) -> None:
    _, _, Wt, _ = data
    mean, std = model.predict_offset(Wt, return_std=True)
    assert mean.shape == std.shape == (len(Wt), 2)
    # metres, within the offsets it was trained on (|d| <= R): not mm, not a normalised target
    assert np.all(np.abs(mean) < 1.5 * R) and np.abs(mean).max() > 0.5 * R
    assert np.all((std > 0) & (std < 0.25 * R))  # an uncertainty in metres, below the range
    assert np.array_equal(mean, model.predict_offset(Wt))
    sign = model.predict_sign(Wt)
    assert sign.shape == (len(Wt), 2) and set(np.unique(sign)) == {-1, 1}
    proba = model.predict_sign_proba(Wt)
    assert proba.shape == (len(Wt), 2) and np.all((proba >= 0) & (proba <= 1))
    decided = np.abs(proba - 0.5) > 1e-9
    assert decided.mean() > 0.9  # the agreement below is checked on (almost) every point
    assert np.array_equal(sign[decided], np.where(proba[decided] > 0.5, 1, -1))
    assert model.fit_warnings_ and all(r["reason"] for r in model.fit_warnings_)


def test_accuracy_on_synthetic(model, data) -> None:
    _, _, Wt, Dt = data
    m = model.evaluate(Wt, Dt)
    for a in ("x", "y"):
        assert m[f"sign_acc_{a}"] >= 0.93, m
        # the mean predictor's RMSE is std(D) ~ 5.8 mm; demand at least 4x better
        assert m[f"rmse_{a}"] < 0.25 * Dt[:, "xy".index(a)].std(), m
        assert 0 < m[f"mean_std_{a}"] < 0.25 * R, m


def test_evaluate_ignores_ties(model, data) -> None:
    _, _, Wt, Dt = data
    Dz = Dt[:20].copy()
    Dz[:5, 0] = 0.0
    m = model.evaluate(Wt[:20], Dz)
    assert m["n_sign_x"] == 15 and m["n_sign_y"] == 20
    expected = np.mean(model.predict_sign(Wt[5:20])[:, 0] == np.sign(Dz[5:, 0]))
    assert m["sign_acc_x"] == pytest.approx(expected)


def test_save_load_roundtrip_identical(model, saved, data) -> None:
    _, _, Wt, _ = data
    loaded = MisalignmentModel.load(saved, expected_config_hash="abc123")
    for fn in ("predict_sign", "predict_sign_proba"):
        assert np.array_equal(getattr(model, fn)(Wt), getattr(loaded, fn)(Wt)), fn
    for a, b in zip(model.predict_offset(Wt, True), loaded.predict_offset(Wt, True), strict=True):
        assert np.array_equal(a, b)
    assert loaded.metadata_["dataset"] == {"n": N_TRAIN}
    assert MisalignmentModel.read_metadata(saved)["config_hash"] == "abc123"
    assert loaded.get_params() == model.get_params()
    assert [p.name for p in saved.parent.iterdir()] == ["model.npz"]  # no temp file left


def test_white_kernel_in_classifier_is_redundant(model, data) -> None:
    """The paper's WhiteKernel in the GPC changes nothing measurable: that is why it is off."""
    W, D, Wt, _ = data
    white = MisalignmentModel(gpc_white_kernel=True, **FAST).fit(W, D)
    assert all("WhiteKernel" in repr(g.kernel_) for g in white.classifiers_)
    assert np.array_equal(white.predict_sign(Wt), model.predict_sign(Wt))
    assert np.abs(white.predict_sign_proba(Wt) - model.predict_sign_proba(Wt)).max() < 0.01


def test_isotropic_subsampled_roundtrip(data, tmp_path) -> None:
    W, D, Wt, _ = data
    m = MisalignmentModel(ard=False, max_opt_points=50, max_train_points=70, **FAST).fit(W, D)
    assert all(idx.size == 70 for idx in m.gpc_train_idx_)
    assert all(g.base_estimator_.X_train_.shape == (70, 6) for g in m.classifiers_)
    loaded = MisalignmentModel.load(m.save(tmp_path / "iso.npz", {}), n_jobs=2)
    assert loaded.n_jobs == 2 and loaded.ard is False
    assert np.array_equal(m.predict_sign_proba(Wt), loaded.predict_sign_proba(Wt))
    assert np.array_equal(m.predict_offset(Wt), loaded.predict_offset(Wt))


def test_config_hash_mismatch(saved) -> None:
    with pytest.raises(ConfigHashMismatchError, match="config_hash='abc123'"):
        MisalignmentModel.load(saved, expected_config_hash="other")
    with pytest.warns(UserWarning, match="force=True"):
        MisalignmentModel.load(saved, expected_config_hash="other", force=True)
    MisalignmentModel.load(saved)  # no expectation: no check


_EXECUTED: list[str] = []


def _record_execution() -> str:
    _EXECUTED.append("pickle payload ran")
    return "boom"


class _Payload:
    def __reduce__(self):
        return (_record_execution, ())


def _rewrite(src: Path, dst: Path, change) -> Path:
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    np.savez(dst, **arrays)  # np.savez pickles object arrays: exactly what an attacker would do
    return dst


def _obj(arrays: dict, key: str) -> None:
    arrays[key] = np.array([_Payload()], dtype=object)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda a: _obj(a, "extra"), "unexpected keys \\['extra'\\]"),
        (lambda a: _obj(a, "W_train"), "cannot be read without pickle"),
        (lambda a: a.pop("gpc_theta_y"), "missing keys \\['gpc_theta_y'\\]"),
        (lambda a: a.update(schema_version=np.array(SCHEMA_VERSION + 1)), "schema version"),
        (lambda a: a.update(x_mean=a["x_mean"].astype(np.float32).astype(str)), "dtype"),
        (lambda a: a.update(gpr_theta_x=a["gpr_theta_x"][:-1]), "does not match"),
        (lambda a: a.update(metadata_json=np.array("{not json")), "not valid JSON"),
        (lambda a: a.update(format=np.array("something.else")), "not a pih model file"),
    ],
)
def test_tampered_file_refused(saved, tmp_path, change, message) -> None:
    bad = _rewrite(saved, tmp_path / "bad.npz", change)
    with pytest.raises(ModelFileError, match=message):
        MisalignmentModel.load(bad)
    assert not _EXECUTED


def test_truncated_and_foreign_files_refused(saved, tmp_path) -> None:
    raw = saved.read_bytes()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ModelFileError, match="not a readable model"):
        MisalignmentModel.load(cut)
    pkl = tmp_path / "model.pkl"
    import pickle

    pkl.write_bytes(pickle.dumps(_Payload()))
    with pytest.raises(ModelFileError):
        MisalignmentModel.load(pkl)
    npy = tmp_path / "bare.npy"
    np.save(npy, np.zeros(3))
    with pytest.raises(ModelFileError, match="bare array"):
        MisalignmentModel.load(npy)
    with pytest.raises(ModelFileError, match="no such"):
        MisalignmentModel.load(tmp_path / "missing.npz")
    # corrupt one member's bytes in place (CRC / zlib error rather than a truncated directory)
    flipped = bytearray(raw)
    with zipfile.ZipFile(saved) as zf:
        info = zf.getinfo("W_train.npy")
    start = info.header_offset + 30 + len(info.filename) + 20
    flipped[start : start + 40] = bytes(40)
    bad = tmp_path / "flipped.npz"
    bad.write_bytes(bytes(flipped))
    with pytest.raises(ModelFileError):
        MisalignmentModel.load(bad)
    assert not _EXECUTED


def test_bad_input_raises(model, data) -> None:
    W, D, _, _ = data
    Wn = W.copy()
    Wn[3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        MisalignmentModel(**FAST).fit(Wn, D)
    with pytest.raises(ValueError, match="NaN"):
        model.predict_offset(Wn)
    Dn = D.copy()
    Dn[0, 0] = np.inf
    with pytest.raises(ValueError, match="NaN or inf"):
        MisalignmentModel(**FAST).fit(W, Dn)
    with pytest.raises(ValueError, match="shape"):
        model.predict_sign(W[:, :5])
    with pytest.raises(ValueError, match="reshape"):
        model.predict_sign_proba(W[0])
    with pytest.raises(ValueError, match="shape"):
        MisalignmentModel(**FAST).fit(W, D[:-1])
    with pytest.raises(ValueError, match="shape"):
        MisalignmentModel(**FAST).fit(W, np.column_stack([D, D[:, :1]]))
    with pytest.raises(ValueError, match="both signs"):
        MisalignmentModel(**FAST).fit(W, np.abs(D))
    with pytest.raises(ValueError, match="length_scale_bounds"):
        MisalignmentModel(length_scale_bounds=(1.0, 0.1)).fit(W, D)
    with pytest.raises(RuntimeError, match="not fitted"):
        MisalignmentModel().predict_offset(W)


def test_save_is_atomic(model, saved, tmp_path, monkeypatch) -> None:
    target = tmp_path / "m.npz"
    target.write_bytes(saved.read_bytes())
    before = target.read_bytes()

    def failing_savez(fh, **arrays):
        fh.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(model_io.np, "savez_compressed", failing_savez)
    with pytest.raises(OSError, match="disk full"):
        model.save(target, {"config_hash": "new"})
    assert target.read_bytes() == before  # old model untouched
    assert [p.name for p in tmp_path.iterdir()] == ["m.npz"]  # temp file removed


def test_metadata_must_be_json(model, tmp_path) -> None:
    with pytest.raises(TypeError, match="not JSON serialisable"):
        model.save(tmp_path / "m.npz", {"bad": object()})


# ---------------------------------------------------------- learners.models.model_io directly
def test_errors_are_defined_in_model_io_and_reexported(saved, tmp_path) -> None:
    """Callers catch the loader's errors by gp's public names: model_io's own classes, in
    gp.__all__, and what MisalignmentModel.load raises (not merely importable from both)."""
    from learners.models import gp

    for cls in (ModelFileError, ConfigHashMismatchError):
        assert cls.__module__ == model_io.__name__ and cls.__name__ in gp.__all__
        assert getattr(model_io, cls.__name__) is cls
    assert issubclass(ConfigHashMismatchError, ModelFileError)
    assert SCHEMA_VERSION == model_io.SCHEMA_VERSION and "SCHEMA_VERSION" in gp.__all__
    np.savez(tmp_path / "foreign.npz", x=np.zeros(1))
    with pytest.raises(ModelFileError):
        MisalignmentModel.load(tmp_path / "foreign.npz")
    with pytest.raises(ConfigHashMismatchError):
        MisalignmentModel.load(saved, expected_config_hash="other")


def test_model_io_roundtrip(model, saved, data) -> None:
    _, _, Wt, _ = data
    loaded = model_io.load_model(saved, MisalignmentModel, expected_config_hash="abc123")
    assert isinstance(loaded, MisalignmentModel)
    assert np.array_equal(loaded.predict_offset(Wt), model.predict_offset(Wt))
    assert model_io.read_metadata(saved)["dataset"] == {"n": N_TRAIN}
    with np.load(saved, allow_pickle=False) as z:  # plain arrays, exactly the documented layout
        assert sorted(z.files) == sorted({**model_io.FILE_LAYOUT, **model_io.OPTIONAL_LAYOUT})
        assert all(z[k].dtype != object for k in z.files)


@pytest.mark.parametrize("key", ["W_train", "x_scale", "metadata_json", "gpc_train_idx_y"])
def test_model_io_refuses_object_arrays(saved, tmp_path, key) -> None:
    bad = _rewrite(saved, tmp_path / "obj.npz", lambda a: _obj(a, key))
    message = f"array '{key}' cannot be read without pickle \\(object dtype\\); refusing to load"
    with pytest.raises(ModelFileError, match=message):
        model_io.load_model(bad, MisalignmentModel)
    with pytest.raises(ModelFileError, match=message):
        model_io.read_metadata(bad)
    assert not _EXECUTED


def test_model_io_refuses_unknown_keys(saved, tmp_path) -> None:
    # A harmless extra float array: refused for the key alone, not for its content.
    bad = _rewrite(saved, tmp_path / "extra.npz", lambda a: a.update(extra_weights=np.ones(3)))
    message = r"unexpected file layout \(missing keys \[\], unexpected keys \['extra_weights'\]\)"
    with pytest.raises(ModelFileError, match=message):
        model_io.load_model(bad, MisalignmentModel)
    with pytest.raises(ModelFileError, match=message):
        model_io.read_metadata(bad)


@pytest.mark.parametrize(
    "key, value, dtype_text",
    [
        ("W_train", lambda a: a.astype(np.int64), "int64 / ndim 2, expected kind 'f' / ndim 2"),
        ("schema_version", lambda a: a.astype(np.float64), "float64 / ndim 0, expected kind 'i'"),
        ("gpc_train_idx_x", lambda a: a.astype(np.float64), "float64 / ndim 1, expected kind 'i'"),
        ("params_json", lambda a: np.frombuffer(str(a).encode(), np.uint8),
         "uint8 / ndim 1, expected kind 'U' / ndim 0"),
        ("x_mean", lambda a: a[None, :], "float64 / ndim 2, expected kind 'f' / ndim 1"),
    ],
)
def test_model_io_refuses_wrong_dtypes(saved, tmp_path, key, value, dtype_text) -> None:
    bad = _rewrite(saved, tmp_path / "dtype.npz", lambda a: a.update({key: value(a[key])}))
    message = f"array '{key}' has dtype {dtype_text}"
    with pytest.raises(ModelFileError, match=message):
        model_io.load_model(bad, MisalignmentModel)


def test_model_io_refuses_config_hash_mismatch_without_force(saved, tmp_path, monkeypatch) -> None:
    def no_refit(self, *args):
        raise AssertionError("a mismatched file must be refused before any refitting")

    with monkeypatch.context() as m:
        m.setattr(MisalignmentModel, "_refit", no_refit)
        with pytest.raises(
            ConfigHashMismatchError,
            match="model was trained with config_hash='abc123', expected 'other'; "
            "retrain or pass force=True",
        ):
            model_io.load_model(saved, MisalignmentModel, expected_config_hash="other")
    # A file without any config_hash cannot satisfy an expectation either.
    unhashed = _rewrite(saved, tmp_path / "nohash.npz",
                        lambda a: a.update(metadata_json=np.array("{}")))
    with pytest.raises(ConfigHashMismatchError, match="config_hash=None, expected 'abc123'"):
        model_io.load_model(unhashed, MisalignmentModel, expected_config_hash="abc123")
    with pytest.warns(UserWarning, match="force=True: loading anyway"):
        forced = model_io.load_model(
            saved, MisalignmentModel, expected_config_hash="other", force=True
        )
    assert forced.metadata_["config_hash"] == "abc123"


def test_fit_with_given_thetas_skips_the_search_and_reproduces_the_model(model, data) -> None:
    Wtr, Dtr, Wte, _ = data
    again = MisalignmentModel(**model.get_params()).fit(Wtr, Dtr, thetas=model.thetas_)
    assert again.fit_warnings_ == []
    np.testing.assert_array_equal(again.predict_offset(Wte), model.predict_offset(Wte))
    np.testing.assert_array_equal(again.predict_sign_proba(Wte), model.predict_sign_proba(Wte))
    with pytest.raises(ValueError, match="thetas must hold"):
        MisalignmentModel().fit(Wtr, Dtr, thetas=(model.thetas_[0], []))
