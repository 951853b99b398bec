"""Gaussian-process model of the peg/hole misalignment from the quasi-static contact wrench.

Reproduces the "Predictive Model for Correcting Misalignment" of Jha et al.: per axis (x, y) a
``GaussianProcessRegressor`` predicts the offset ``d_i`` (metres) and a
``GaussianProcessClassifier`` predicts its sign, both from the 6-D wrench
``w = [Fx, Fy, Fz (N), Mx, My, Mz (N m)]``.

Kernels (inputs are standardised, so length-scales are in units of one input scale):

* regressor: ``C * RBF + WhiteKernel`` (the paper's RBF + white sum; the constant ``C`` lets the
  signal amplitude be learned instead of being pinned to the target variance), ``normalize_y``.
* classifier: ``C * RBF``. The paper uses the same sum-kernel here, but for a Laplace GPC the
  Bernoulli likelihood already models label noise and a white term only adds latent jitter that
  the amplitude dwarfs. Measured on synthetic data: fitted on all 1,200 points its noise level
  collapses to the lower bound (1e-5, with the ConvergenceWarning); on subsamples it stays at a
  negligible ~0.01 against a latent variance of 100. Length-scales, accuracy and log-loss are
  unchanged (max |p difference| 4e-4), but the hyper-parameter search is 3x slower (one axis,
  1,200 points, no restarts: 34 s -> 106 s). So it is dropped; ``gpc_white_kernel=True`` restores
  it.

Speed (2 shared cores, sklearn 1.9, 1,200 synthetic probes, ARD, 1 BLAS thread): searching the
hyper-parameters on all points costs 32 s per GPR axis (1 restart) and 20 s per GPC axis without
any restart (48 s with the white term), i.e. minutes for the paper's 2 x (GPR + GPC) with
restarts. Instead they are searched on a random subsample of ``max_opt_points=400`` (GPR ~2 s,
GPC ~3 s per axis with 1 restart) and the final models are refitted on all points with
``optimizer=None``: whole ``fit`` 12.5 s (n_jobs=1), same held-out RMSE (0.48 mm both axes vs
0.48/0.476 mm when searching on all points) and sign accuracy (0.996 vs 0.995). n_jobs=2 gave
9.3 s on idle cores but 16.5 s when the cores were shared, so the default is 1. ARD beats an
isotropic RBF by ~7 % RMSE (0.515/0.504 mm) at ~4x the search cost, so it stays the default.
Loading (refit with fixed hyper-parameters; the GPC still runs its Laplace Newton iterations on
all points) takes 1.9 s at 1,200 points; ``max_train_points`` caps the classifier's set.

Input scaling (issue 21). Each wrench component is divided by its training std, but never by
less than ``input_floor`` (forces, moments): the finest step a wrist sensor reports, the FT 300's
0.01 N and 0.001 N·m. A component whose training spread is below that floor varies less than a
sensor can resolve, so it carries no information a robot could use and is left out of the
kernels (held at zero after scaling). Why: with the std alone, a channel the simulator holds
constant (the GAC holds Fz to 2 µN over 1,200 noise-free probes) gets a scale of micro-newtons,
any real sensor's reading then lies thousands of scales from every training point, the kernel
vanishes and every prediction falls back to the prior (held-out sign accuracy 0.53 on the
real-sensor row). The floor is the default; ``input_floor=None`` is the old scaling, which
models saved before it load with (``pih sensor-study`` measures both).

The file format (pickle-free ``.npz``, its validation and the config-hash check) lives in
:mod:`learners.models.model_io`; ``MisalignmentModel.save`` / ``load`` / ``read_metadata``
delegate to it, and ``ModelFileError`` / ``ConfigHashMismatchError`` are re-exported here.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from joblib import Parallel, delayed
from sklearn.base import BaseEstimator
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessClassifier, GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, Kernel, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C
from threadpoolctl import threadpool_limits

from learners.models import model_io
from learners.models.model_io import (
    AXES,
    N_WRENCH,
    SCHEMA_VERSION,
    ConfigHashMismatchError,
    ModelFileError,
)

#: [N, N·m] Default scale floor of the force and moment inputs: the Robotiq FT 300's transport
#: step (forces sent as integers of 0.01 N, moments of 0.001 N·m; ../shared/sensors.md).
DEFAULT_INPUT_FLOOR: tuple[float, float] = (0.01, 0.001)

__all__ = [
    "DEFAULT_INPUT_FLOOR",
    "SCHEMA_VERSION",
    "AXES",
    "ModelFileError",
    "ConfigHashMismatchError",
    "MisalignmentModel",
]

# ConvergenceWarnings that are expected and harmless: (model tag prefix, message pattern, reason).
# Any other ConvergenceWarning is re-emitted by ``fit`` as "unexplained".
_EXPLAINED_WARNINGS: list[tuple[str, re.Pattern[str], str]] = [
    (
        "gp",
        re.compile(r"length_scale is close to the specified upper bound"),
        "ARD length-scale at its upper bound: the kernel is flat along that standardised input, "
        "i.e. the wrench component is irrelevant for this axis and is switched off.",
    ),
    (
        "gpc",
        re.compile(r"constant_value is close to the specified upper bound"),
        "classifier amplitude at its cap: for (nearly) separable signs the maximum-likelihood "
        "latent amplitude grows without limit; the cap is a deliberate regulariser (measured on "
        "synthetic data: same accuracy, 3-4x lower held-out log-loss than caps of 1e3/1e4).",
    ),
    (
        "gpr",
        re.compile(r"noise_level is close to the specified lower bound"),
        "regressor white noise at its lower bound (1e-5 of the target variance, ~20 µm): the "
        "simulated wrench is deterministic, so on small noise-free datasets the likelihood "
        "prefers no noise at all; seen with 30-150 probes, not with 1,200 or with sensor noise.",
    ),
    (
        "gpc",
        re.compile(r"noise_level is close to the specified lower bound"),
        "white noise at its lower bound: for the Laplace GPC the Bernoulli likelihood already "
        "models label noise, so the optimiser switches the white term off.",
    ),
]


def _check_W(W: Any) -> np.ndarray:
    """Validate a wrench batch early: sklearn's errors on bad shapes are cryptic."""
    W = np.asarray(W, dtype=np.float64)
    if W.ndim != 2 or W.shape[1] != N_WRENCH:
        raise ValueError(
            f"W must have shape (N, {N_WRENCH}) [Fx, Fy, Fz, Mx, My, Mz]; got {W.shape}"
            + (" (use W.reshape(1, -1) for a single wrench)" if W.ndim == 1 else "")
        )
    if W.shape[0] == 0:
        raise ValueError("W is empty")
    if not np.all(np.isfinite(W)):
        raise ValueError("W contains NaN or inf")
    return W


def _check_D(D: Any, n: int) -> np.ndarray:
    D = np.asarray(D, dtype=np.float64)
    if D.shape != (n, len(AXES)):
        raise ValueError(f"D must have shape ({n}, {len(AXES)}) [dx, dy] in metres; got {D.shape}")
    if not np.all(np.isfinite(D)):
        raise ValueError("D contains NaN or inf")
    return D


def _check_bounds(name: str, bounds: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a (low, high) pair of floats; got {bounds!r}") from exc
    if not (0.0 < lo < hi < np.inf):
        raise ValueError(f"{name} must satisfy 0 < low < high < inf; got {bounds!r}")
    return lo, hi


def _subsample(rng: np.random.RandomState, idx: np.ndarray, cap: int | None) -> np.ndarray:
    """Sorted random subset of ``idx`` of size ``cap`` (all of ``idx`` if ``cap`` is None)."""
    if cap is None or idx.size <= cap:
        return idx
    return np.sort(rng.choice(idx, size=cap, replace=False))


def _run_quietly(fn: Any, args: tuple, tag: str) -> tuple[Any, list[dict[str, Any]]]:
    """Run ``fn(*args)`` recording ConvergenceWarnings (joblib workers would lose them)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        out = fn(*args)
    records: list[dict[str, Any]] = []
    for w in caught:
        if issubclass(w.category, ConvergenceWarning):
            msg = str(w.message)
            reason = next(
                (
                    r
                    for pre, pat, r in _EXPLAINED_WARNINGS
                    if tag.startswith(pre) and pat.search(msg)
                ),
                None,
            )
            records.append({"model": tag, "message": msg, "reason": reason})
        else:  # not ours to judge: pass it on unchanged
            records.append(
                {
                    "model": tag,
                    "message": str(w.message),
                    "reason": "__reraise__",
                    "category": w.category,
                }
            )
    return out, records


def _optimise_gpr(kernel: Kernel, X: np.ndarray, y: np.ndarray, restarts: int, seed: int):
    gpr = GaussianProcessRegressor(
        kernel=kernel, normalize_y=True, n_restarts_optimizer=restarts, random_state=seed
    )
    return gpr.fit(X, y).kernel_.theta


def _optimise_gpc(kernel: Kernel, X: np.ndarray, y: np.ndarray, restarts: int, seed: int):
    # warm_start reuses the previous Newton mode between L-BFGS evaluations: ~2x faster search.
    gpc = GaussianProcessClassifier(
        kernel=kernel, n_restarts_optimizer=restarts, random_state=seed, warm_start=True
    )
    return gpc.fit(X, y).kernel_.theta


def _final_gpr(kernel: Kernel, theta: np.ndarray, X: np.ndarray, y: np.ndarray):
    gpr = GaussianProcessRegressor(
        kernel=kernel.clone_with_theta(theta), normalize_y=True, optimizer=None
    )
    return gpr.fit(X, y)


def _final_gpc(kernel: Kernel, theta: np.ndarray, X: np.ndarray, y: np.ndarray):
    # optimizer=None still runs the Laplace Newton iterations, twice: once for the reported
    # log-marginal likelihood, once for the prediction temporaries. On a fresh estimator the first
    # run starts from f = 0 and warm_start lets the second start from its mode, so the result
    # still depends only on (theta, X, y) -- fit and load stay bit-identical -- at ~half the cost
    # (measured 2.8 s -> 1.5 s per axis at 1,200 points, 2 BLAS threads).
    gpc = GaussianProcessClassifier(
        kernel=kernel.clone_with_theta(theta), optimizer=None, warm_start=True
    )
    return gpc.fit(X, y)


class MisalignmentModel(BaseEstimator):
    """Per-axis GP regressor (offset) and classifier (sign of offset) on the contact wrench.

    Parameters
    ----------
    ard : bool
        One RBF length-scale per wrench component (True) or a single shared one.
    n_restarts_optimizer : int
        Extra random L-BFGS starts per hyper-parameter search (sklearn semantics).
    length_scale_bounds, amplitude_bounds, noise_level_bounds : (float, float)
        Bounds in standardised input / normalised target units for the regressor kernel.
    gpc_amplitude_bounds : (float, float)
        Bounds of the classifier's latent variance. Near-separable signs push it to the upper
        bound; the cap of 1e2 is deliberate (better held-out log-loss than 1e3 or 1e4).
    gpc_white_kernel : bool
        Add the paper's WhiteKernel to the classifier too (it collapses; see module docstring).
    max_opt_points : int or None
        Hyper-parameters are searched on at most this many random points (None: all).
    max_train_points : int or None
        Cap on the classifier's final training set (prediction and load cost is O(n^3) in it).
    n_jobs : int
        Processes for the four independent GP fits (joblib semantics).
    blas_threads : int or None
        BLAS threads while fitting (None: library default). The matrices (<= 1,200^2) gain
        nothing from threading and busy-waiting OpenBLAS threads collapse when the cores are
        shared: fit at 1,200 points took 47-62 s with 2 BLAS threads vs 13.4 s with 1.
    random_state : int
        Seed for subsampling and optimiser restarts.
    input_floor : (float, float) or None
        Smallest scale [N, N·m] of the force and moment inputs; components that vary less over
        the training set are left out of the kernels (module docstring; ``DEFAULT_INPUT_FLOOR``
        is the FT 300's step, and the default). None: the old scaling, by the training std
        alone, all six components read (how models saved before the floor load).

    Attributes set by ``fit``: ``x_mean_``, ``x_scale_``, ``active_inputs_`` (the wrench
    components the kernels read), ``W_train_``, ``D_train_``,
    ``regressors_``, ``classifiers_``, ``gpc_train_idx_`` (rows used per classifier),
    ``thetas_`` (the log-hyper-parameters found or given),
    ``fit_warnings_`` (ConvergenceWarnings with the reason they are harmless, or None).
    """

    def __init__(
        self,
        *,
        ard: bool = True,
        n_restarts_optimizer: int = 1,
        length_scale_bounds: tuple[float, float] = (1e-2, 1e2),
        amplitude_bounds: tuple[float, float] = (1e-2, 1e2),
        noise_level_bounds: tuple[float, float] = (1e-5, 1e1),
        gpc_amplitude_bounds: tuple[float, float] = (1e-2, 1e2),
        gpc_white_kernel: bool = False,
        max_opt_points: int | None = 400,
        max_train_points: int | None = None,
        n_jobs: int = 1,
        blas_threads: int | None = 1,
        random_state: int = 0,
        input_floor: tuple[float, float] | None = DEFAULT_INPUT_FLOOR,
    ) -> None:
        self.ard = ard
        self.n_restarts_optimizer = n_restarts_optimizer
        self.length_scale_bounds = length_scale_bounds
        self.amplitude_bounds = amplitude_bounds
        self.noise_level_bounds = noise_level_bounds
        self.gpc_amplitude_bounds = gpc_amplitude_bounds
        self.gpc_white_kernel = gpc_white_kernel
        self.max_opt_points = max_opt_points
        self.max_train_points = max_train_points
        self.n_jobs = n_jobs
        self.blas_threads = blas_threads
        self.random_state = random_state
        self.input_floor = input_floor

    # ------------------------------------------------------------------ kernels
    def _check_params(self) -> None:
        for name in (
            "length_scale_bounds",
            "amplitude_bounds",
            "noise_level_bounds",
            "gpc_amplitude_bounds",
        ):
            _check_bounds(name, getattr(self, name))
        if (
            int(self.n_restarts_optimizer) != self.n_restarts_optimizer
            or self.n_restarts_optimizer < 0
        ):
            raise ValueError("n_restarts_optimizer must be a non-negative integer")
        for name in ("max_opt_points", "max_train_points"):
            v = getattr(self, name)
            if v is not None and (int(v) != v or v < 10):
                raise ValueError(f"{name} must be None or an integer >= 10; got {v!r}")
        if self.input_floor is not None:
            try:
                floor = np.asarray(self.input_floor, dtype=np.float64)
            except (TypeError, ValueError):
                floor = np.full(1, np.nan)
            if floor.shape != (2,) or not np.all(np.isfinite(floor)) or np.any(floor <= 0):
                raise ValueError("input_floor must be None or two positive numbers "
                                 f"(force [N], moment [N·m]); got {self.input_floor!r}")
        if self.blas_threads is not None and (
            int(self.blas_threads) != self.blas_threads or self.blas_threads < 1
        ):
            raise ValueError(f"blas_threads must be None or >= 1; got {self.blas_threads!r}")

    def _length_scale_init(self) -> float | np.ndarray:
        return np.ones(N_WRENCH) if self.ard else 1.0

    def _gpr_kernel(self) -> Kernel:
        return C(1.0, _check_bounds("amplitude_bounds", self.amplitude_bounds)) * RBF(
            self._length_scale_init(),
            _check_bounds("length_scale_bounds", self.length_scale_bounds),
        ) + WhiteKernel(1e-2, _check_bounds("noise_level_bounds", self.noise_level_bounds))

    def _gpc_kernel(self) -> Kernel:
        k = C(1.0, _check_bounds("gpc_amplitude_bounds", self.gpc_amplitude_bounds)) * RBF(
            self._length_scale_init(),
            _check_bounds("length_scale_bounds", self.length_scale_bounds),
        )
        if self.gpc_white_kernel:
            k = k + WhiteKernel(1e-2, _check_bounds("noise_level_bounds", self.noise_level_bounds))
        return k

    # --------------------------------------------------------------------- fit
    def fit(self, W: Any, D: Any,
            thetas: tuple[list[np.ndarray], list[np.ndarray]] | None = None
            ) -> MisalignmentModel:
        """Fit both axes; ``D[:, i] == 0`` rows are left out of the sign classifier (no label).

        ``thetas`` (another fitted model's ``thetas_``: the regressors' and classifiers'
        log-hyper-parameters) skips the hyper-parameter search, e.g. to refit many random splits
        of one study cheaply with the hyper-parameters found on the first.
        """
        self._check_params()
        W = _check_W(W)
        D = _check_D(D, W.shape[0])
        if W.shape[0] < 10:
            raise ValueError(f"need at least 10 training points; got {W.shape[0]}")
        self._set_scaler(W)
        Xs = self._scale(W)
        rng = np.random.RandomState(self.random_state)
        seeds = rng.randint(0, 2**31 - 1, size=2 * len(AXES))

        gpc_idx: list[np.ndarray] = []
        labels: list[np.ndarray] = []
        for i, a in enumerate(AXES):
            nz = np.flatnonzero(D[:, i] != 0.0)
            s = np.sign(D[nz, i])
            if np.unique(s).size < 2:
                raise ValueError(f"axis {a}: training offsets need both signs for the classifier")
            idx = _subsample(rng, nz, self.max_train_points)
            if np.unique(np.sign(D[idx, i])).size < 2:
                raise ValueError(f"axis {a}: classifier subsample holds a single sign")
            gpc_idx.append(idx.astype(np.int64))
            labels.append(np.sign(D[idx, i]).astype(np.int64))

        all_idx = np.arange(W.shape[0])
        jobs = []
        restarts = int(self.n_restarts_optimizer)
        for i, a in enumerate(AXES):
            sub = _subsample(rng, all_idx, self.max_opt_points)
            jobs.append(
                (
                    f"gpr_{a}",
                    _optimise_gpr,
                    self._gpr_kernel(),
                    Xs[sub],
                    D[sub, i],
                    restarts,
                    int(seeds[2 * i]),
                )
            )
        for i, a in enumerate(AXES):
            pos = _subsample(rng, np.arange(gpc_idx[i].size), self.max_opt_points)
            if np.unique(labels[i][pos]).size < 2:  # pathological imbalance: search on all
                pos = np.arange(gpc_idx[i].size)
            jobs.append(
                (
                    f"gpc_{a}",
                    _optimise_gpc,
                    self._gpc_kernel(),
                    Xs[gpc_idx[i][pos]],
                    labels[i][pos],
                    restarts,
                    int(seeds[2 * i + 1]),
                )
            )

        if thetas is not None:  # no search: the given log-hyper-parameters
            gpr_fixed, gpc_fixed = thetas
            thetas = [np.asarray(t, dtype=np.float64) for t in [*gpr_fixed, *gpc_fixed]]
            if len(thetas) != len(jobs):
                raise ValueError(f"thetas must hold {len(AXES)} regressor and "
                                 f"{len(AXES)} classifier theta arrays")
            self.fit_warnings_ = []
        else:
            with threadpool_limits(limits=self.blas_threads):
                results = Parallel(n_jobs=self.n_jobs)(
                    delayed(_run_quietly)(f, tuple(args), tag) for tag, f, *args in jobs
                )
            thetas = [np.asarray(t, dtype=np.float64) for t, _ in results]
            self.fit_warnings_ = self._handle_warnings([r for _, recs in results for r in recs])
        self.thetas_ = (thetas[: len(AXES)], thetas[len(AXES) :])

        self.W_train_ = W.copy()
        self.D_train_ = D.copy()
        self.gpc_train_idx_ = gpc_idx
        self._refit(thetas[: len(AXES)], thetas[len(AXES) :])
        return self

    @staticmethod
    def _handle_warnings(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
        """Keep explained ConvergenceWarnings as records; re-emit the rest so none go unseen."""
        kept = []
        for r in records:
            if r["reason"] == "__reraise__":
                warnings.warn(f"[{r['model']}] {r['message']}", r["category"], stacklevel=3)
            elif r["reason"] is None:
                warnings.warn(
                    f"[{r['model']}] unexplained: {r['message']}", ConvergenceWarning, stacklevel=3
                )
                kept.append(r)
            else:
                kept.append(r)
        return kept

    def _set_scaler(self, W: np.ndarray) -> None:
        self.x_mean_ = W.mean(axis=0)
        scale = W.std(axis=0)
        if self.input_floor is None:  # the old scaling: the training std, every component
            # A constant wrench channel carries no information; avoid dividing by zero.
            self.x_scale_ = np.where(scale > 1e-12 * max(1.0, float(np.abs(W).max())), scale,
                                     1.0)
            self.active_inputs_ = np.ones(N_WRENCH, dtype=bool)
            return
        force_floor, moment_floor = (float(v) for v in self.input_floor)
        floor = np.array([force_floor] * 3 + [moment_floor] * 3)
        self.active_inputs_ = scale >= floor
        if not self.active_inputs_.any():
            raise ValueError(
                "every wrench component varies less than input_floor "
                f"{tuple(self.input_floor)} [N, N·m] over the training set (stds "
                f"{np.array2string(scale, precision=3)}): nothing a sensor could resolve"
            )
        self.x_scale_ = np.maximum(scale, floor)

    def _scale(self, W: np.ndarray) -> np.ndarray:
        Xs = (W - self.x_mean_) / self.x_scale_
        Xs[:, ~self.active_inputs_] = 0.0  # components the training set never resolved
        return Xs

    def _refit(self, gpr_thetas: list[np.ndarray], gpc_thetas: list[np.ndarray]) -> None:
        """Final models on all stored data with fixed hyper-parameters (shared by fit and load)."""
        Xs = self._scale(self.W_train_)
        tasks = [
            (_final_gpr, self._gpr_kernel(), gpr_thetas[i], Xs, self.D_train_[:, i])
            for i in range(len(AXES))
        ]
        tasks += [
            (
                _final_gpc,
                self._gpc_kernel(),
                gpc_thetas[i],
                Xs[self.gpc_train_idx_[i]],
                np.sign(self.D_train_[self.gpc_train_idx_[i], i]).astype(np.int64),
            )
            for i in range(len(AXES))
        ]
        with threadpool_limits(limits=self.blas_threads):
            models = Parallel(n_jobs=self.n_jobs)(delayed(f)(*args) for f, *args in tasks)
        self.regressors_ = list(models[: len(AXES)])
        self.classifiers_ = list(models[len(AXES) :])

    # ----------------------------------------------------------------- predict
    def _check_fitted(self) -> None:
        if not hasattr(self, "regressors_"):
            raise RuntimeError("MisalignmentModel is not fitted; call fit() or load() first")

    def predict_offset(
        self, W: Any, return_std: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Offset (N, 2) in metres; std (N, 2) includes the fitted white-noise term."""
        self._check_fitted()
        Xs = self._scale(_check_W(W))
        outs = [g.predict(Xs, return_std=return_std) for g in self.regressors_]
        if return_std:
            return (np.column_stack([m for m, _ in outs]), np.column_stack([s for _, s in outs]))
        return np.column_stack(outs)

    def predict_sign_proba(self, W: Any) -> np.ndarray:
        """Probability (N, 2) that the offset along each axis is positive."""
        self._check_fitted()
        Xs = self._scale(_check_W(W))
        cols = []
        for g in self.classifiers_:
            pos = int(np.flatnonzero(g.classes_ == 1)[0])
            cols.append(g.predict_proba(Xs)[:, pos])
        return np.column_stack(cols)

    def predict_sign(self, W: Any) -> np.ndarray:
        """Sign (N, 2) in {-1, +1}: the classifier's MAP decision (sign of the latent mean)."""
        self._check_fitted()
        Xs = self._scale(_check_W(W))
        return np.column_stack([g.predict(Xs) for g in self.classifiers_]).astype(np.int64)

    def evaluate(self, W: Any, D: Any) -> dict[str, float]:
        """Held-out metrics per axis: RMSE (m), sign accuracy (d == 0 ignored), mean std (m)."""
        W = _check_W(W)
        D = _check_D(D, W.shape[0])
        mean, std = self.predict_offset(W, return_std=True)
        sign = self.predict_sign(W)
        out: dict[str, float] = {"n": float(W.shape[0])}
        for i, a in enumerate(AXES):
            out[f"rmse_{a}"] = float(np.sqrt(np.mean((mean[:, i] - D[:, i]) ** 2)))
            counted = D[:, i] != 0.0
            out[f"n_sign_{a}"] = float(counted.sum())
            out[f"sign_acc_{a}"] = (
                float(np.mean(sign[counted, i] == np.sign(D[counted, i])))
                if counted.any()
                else float("nan")
            )
            out[f"mean_std_{a}"] = float(np.mean(std[:, i]))
        return out

    # ------------------------------------------------------------- persistence
    def save(self, path: str | os.PathLike[str], metadata: Mapping[str, Any] | None = None) -> Path:
        """Write a pickle-free ``.npz`` atomically; see
        :func:`learners.models.model_io.save_model`."""
        return model_io.save_model(self, path, metadata)

    @staticmethod
    def read_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
        """Metadata of a saved model without refitting (validates the file layout)."""
        return model_io.read_metadata(path)

    @classmethod
    def load(
        cls,
        path: str | os.PathLike[str],
        expected_config_hash: str | None = None,
        force: bool = False,
        n_jobs: int | None = None,
    ) -> MisalignmentModel:
        """Rebuild a saved model; refuses foreign, tampered or config-mismatched files.

        See :func:`learners.models.model_io.load_model`: the GPs are refitted with
        ``optimizer=None`` from the stored hyper-parameters, which reproduces the saved model's
        predictions bit for
        bit (same library versions and BLAS). ``n_jobs`` overrides the stored value.
        """
        return model_io.load_model(
            path, cls, expected_config_hash=expected_config_hash, force=force, n_jobs=n_jobs
        )
