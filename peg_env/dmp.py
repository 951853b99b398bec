"""Discrete dynamic movement primitives (DMPs) learned from a single demonstration.

Jha et al. learn one DMP per Cartesian component of the end-effector position from one
joystick demonstration and roll it out to a new start ``x0`` and goal ``g``.  All
formulations here share the time-scaled, critically damped transformation system

    tau^2 xdd = alpha_z * (beta_z * (g - x) - tau * xd) + F(t),

the canonical phase ``z(t) = exp(-alpha_x * t / tau)`` and normalised Gaussian basis
functions in ``z`` (centres equally spaced in *time*).  They differ in the forcing term F:

``"robust"`` (default)
    Pastor/Hoffmann (2009) style: ``F = K * (z * f(z) - (g - x0) * gate(t))`` with
    ``K = alpha_z * beta_z``, i.e. a spring towards the moving target
    ``x0 + (g - x0) * (1 - gate(t))`` plus a learned shape ``z * f(z)`` in metres that is
    *not* multiplied by ``g - x0``.  A goal level with the start on some axis, or on the
    other side of it, therefore neither flattens nor mirrors the demonstrated shape.
    Pastor et al. gate with the phase ``z``; that blends a goal change in with a profile
    unrelated to the demonstration and leaves ~2.5 % of the goal displacement un-converged
    at ``t = tau``.  By default (``gate="learned"``) the gate is instead fitted (same basis,
    ``gate = z * h(z)``) so that the spring alone would carry the end-effector along the
    chord start->goal with the demonstration's own progress profile; ``f`` then only holds
    the demonstrated deviation from that chord (the bow).  A rollout to a new start/goal is
    thus "new chord, demonstrated timing, demonstrated bow" and still ends at rest on the
    goal.  ``gate="exponential"`` uses ``exp(-alpha_g * t / tau)``; with ``alpha_g = alpha_x``
    this is exactly Pastor et al. (2009).  If the demonstration returns to its start (no
    chord) the exponential gate is used.  This is the default because approach goals (hole
    positions) change on all axes, including axes on which the demonstration barely moved.

``"ijspeert"``
    Ijspeert et al. (2013): ``F = z * f(z) * (g - x0)``, with f fitted to the demonstration
    divided by its own amplitude.  The rollout is then an exact per-axis affine image of the
    demonstration, which mirrors the shape when ``g - x0`` changes sign and flattens it when
    ``g - x0 -> 0``.  Guard: axes on which the demonstration amplitude is below
    ``amplitude_tol`` times the demonstration's extent are not scaled at all (otherwise the
    fit divides by ~0), and the per-rollout scale factor is clipped to ``+-max_scale``.

``"movement_primitives"``
    The conventions of the ``movement-primitives`` package (Fabisch): ``F = z * f(z)`` with
    no amplitude scaling and no goal-offset term, weights from one global ridge regression
    (least squares for ``regularization=0``), basis widths such that neighbours overlap at
    0.8, derivatives by ``np.gradient`` with the final velocity/acceleration forced to zero,
    and semi-implicit Euler integration that evaluates the phase at the end of each
    internal step.  It exists to cross-check this implementation against that package.

The "robust" and "ijspeert" formulations fit weights by locally weighted regression (one
weighted least-squares problem per basis function) and integrate with classical RK4.  The
forcing term depends only on time, so the integration is a fixed linear recurrence driven by
a precomputed input, which keeps rollouts fast enough for planning loops.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["DMP", "DMPTrajectory", "FORMULATIONS", "MIN_SAMPLES", "shape_error", "motion_extent"]

FORMULATIONS = ("robust", "ijspeert", "movement_primitives")
MIN_SAMPLES = 10
#: Canonical decay such that the phase has fallen to 0.01 at t = tau.
DEFAULT_ALPHA_X = math.log(100.0)


class DMPTrajectory(NamedTuple):
    """Sampled DMP rollout: times (T,), positions, velocities and accelerations (T, D)."""

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray


def _as_time(t: object) -> np.ndarray:
    arr = np.asarray(t, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"t must be one-dimensional, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("t contains NaN or inf")
    if arr.size >= 2 and not np.all(np.diff(arr) > 0):
        bad = int(np.argmax(np.diff(arr) <= 0))
        raise ValueError(
            f"t must be strictly increasing; t[{bad + 1}]={arr[bad + 1]} <= t[{bad}]={arr[bad]}"
        )
    return arr


def _as_positions(x: object, n_samples: int) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"x must have shape (T, D), got {arr.shape}")
    if arr.shape[0] != n_samples:
        raise ValueError(f"shape mismatch: t has {n_samples} samples but x has {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("x contains NaN or inf")
    return arr


def _as_point(p: object, n_dims: int, name: str) -> np.ndarray:
    arr = np.asarray(p, dtype=float).reshape(-1)
    if arr.shape != (n_dims,):
        raise ValueError(f"{name} must have {n_dims} components, got shape {np.shape(p)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def motion_extent(x: np.ndarray) -> float:
    """Largest per-axis range of a (T, D) trajectory: the scale errors are quoted against."""
    x = np.asarray(x, dtype=float)
    return float(np.max(np.ptp(x, axis=0)))


def shape_error(
    demo_t: np.ndarray, demo_x: np.ndarray, t: np.ndarray, x: np.ndarray
) -> float:
    """How far a rollout's shape is from the demonstration's, as a fraction of its extent.

    Both trajectories are split into "travel along the chord start->goal with the
    demonstration's timing" plus a residual (the bow).  With ``s(t)`` the demonstration's
    progress along its own chord (projection, 0 at start, 1 at the end) at normalised time,
    the residual of any trajectory is ``r(t) = x(t) - x(0) - (x(end) - x(0)) * s(t)``.  The
    metric is ``RMS_t ||r_rollout - r_demo|| / extent(demo)``.  It is zero when the rollout
    traverses its new chord with the demonstrated timing and carries the same bow; a flattened
    bow scores ``RMS(bow)/extent`` and a mirrored one twice that, so it catches exactly the
    failures of the classic (g - x0) scaling, which an affine per-axis normalisation would
    hide (mirroring *is* an affine map) or make undefined (g - x0 = 0).  The rollout is
    compared at the demonstration's normalised times by linear interpolation, so it may be
    sampled differently.
    """
    demo_t = _as_time(demo_t)
    demo_x = _as_positions(demo_x, demo_t.size)
    t = _as_time(t)
    x = _as_positions(x, t.size)
    if x.shape[1] != demo_x.shape[1]:
        raise ValueError("shape mismatch: rollout and demonstration have different dimensions")
    tn_demo = (demo_t - demo_t[0]) / (demo_t[-1] - demo_t[0])
    tn = (t - t[0]) / (t[-1] - t[0])
    xr = np.column_stack([np.interp(tn_demo, tn, x[:, d]) for d in range(x.shape[1])])
    chord = demo_x[-1] - demo_x[0]
    chord2 = float(chord @ chord)
    if chord2 <= 0.0:
        raise ValueError("demonstration starts and ends at the same point; no chord to follow")
    s = (demo_x - demo_x[0]) @ chord / chord2
    r_demo = demo_x - demo_x[0] - np.outer(s, chord)
    r_roll = xr - xr[0] - np.outer(s, xr[-1] - xr[0])
    return float(np.sqrt(np.mean(np.sum((r_roll - r_demo) ** 2, axis=1))) / motion_extent(demo_x))


class DMP:
    """One discrete DMP per dimension, fitted to a single demonstration.

    Parameters
    ----------
    n_basis:
        Gaussian basis functions per dimension.
    alpha_z, beta_z:
        Transformation-system gains; ``beta_z = alpha_z / 4`` (default) is critically damped.
    alpha_x:
        Canonical-system decay; the default makes the phase 0.01 at ``t = duration``.
    formulation:
        ``"robust"`` (default), ``"ijspeert"`` or ``"movement_primitives"``; see module doc.
    alpha_g:
        Decay of the exponential goal-offset gate (default ``alpha_z / 2``, the natural
        frequency, so that ~3e-4 of a goal change is left at ``t = tau``).
    gate:
        ``"learned"`` (default) or ``"exponential"`` goal-offset gate of the robust
        formulation; see module doc.
    overlap:
        Value a basis function takes at its neighbour's centre; sets the widths.  Default 0.2
        for locally weighted regression (local kernels have less bias), 0.8 in
        movement_primitives mode.
    regularization:
        Ridge term.  Default 1e-10 for LWR (keeps empty kernels finite), 0 otherwise.
    int_dt:
        Largest internal integration step in seconds; output samples are every ``dt``.
    amplitude_tol, max_scale:
        Guards of the ijspeert formulation (see module doc).
    """

    def __init__(
        self,
        n_basis: int = 50,
        alpha_z: float = 25.0,
        beta_z: float | None = None,
        alpha_x: float = DEFAULT_ALPHA_X,
        formulation: str = "robust",
        alpha_g: float | None = None,
        gate: str = "learned",
        overlap: float | None = None,
        regularization: float | None = None,
        int_dt: float = 1e-3,
        amplitude_tol: float = 0.05,
        max_scale: float = 10.0,
    ) -> None:
        self.n_basis = n_basis
        self.alpha_z = alpha_z
        self.beta_z = beta_z
        self.alpha_x = alpha_x
        self.formulation = formulation
        self.alpha_g = alpha_g
        self.gate = gate
        self.overlap = overlap
        self.regularization = regularization
        self.int_dt = int_dt
        self.amplitude_tol = amplitude_tol
        self.max_scale = max_scale

    # ------------------------------------------------------------------ parameters
    def _check_params(self) -> None:
        if self.formulation not in FORMULATIONS:
            raise ValueError(f"formulation must be one of {FORMULATIONS}, got {self.formulation!r}")
        if self.gate not in ("learned", "exponential"):
            raise ValueError(f"gate must be 'learned' or 'exponential', got {self.gate!r}")
        if int(self.n_basis) != self.n_basis or self.n_basis < 2:
            raise ValueError(f"n_basis must be an integer >= 2, got {self.n_basis}")
        for name in ("alpha_z", "alpha_x", "int_dt"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive and finite, got {value}")
        if not 0.0 < self._overlap < 1.0:
            raise ValueError(f"overlap must lie in (0, 1), got {self._overlap}")
        if self._beta_z <= 0 or self._alpha_g <= 0 or self._regularization < 0:
            raise ValueError("beta_z and alpha_g must be positive and regularization >= 0")

    @property
    def _beta_z(self) -> float:
        return self.alpha_z / 4.0 if self.beta_z is None else float(self.beta_z)

    @property
    def _alpha_g(self) -> float:
        return self.alpha_z / 2.0 if self.alpha_g is None else float(self.alpha_g)

    @property
    def _overlap(self) -> float:
        if self.overlap is not None:
            return float(self.overlap)
        return 0.8 if self.formulation == "movement_primitives" else 0.2

    @property
    def _regularization(self) -> float:
        if self.regularization is not None:
            return float(self.regularization)
        return 0.0 if self.formulation == "movement_primitives" else 1e-10

    # ------------------------------------------------------------------ basis functions
    def _phase(self, t: np.ndarray, tau: float) -> np.ndarray:
        return np.exp(-self.alpha_x * np.asarray(t, dtype=float) / tau)

    def _make_basis(self) -> tuple[np.ndarray, np.ndarray]:
        # Centres equally spaced in time map to phase values; the width makes each Gaussian
        # take the value `overlap` at the next centre.
        centers = np.exp(-self.alpha_x * np.arange(self.n_basis) / (self.n_basis - 1))
        widths = np.empty(self.n_basis)
        widths[:-1] = -math.log(self._overlap) / np.diff(centers) ** 2
        widths[-1] = widths[-2]
        return centers, widths

    def _log_activations(self, z: np.ndarray) -> np.ndarray:
        """Log of the unnormalised Gaussian activations, shape (n_basis, T)."""
        return -self.widths_[:, None] * (z[None, :] - self.centers_[:, None]) ** 2

    def _normalized(self, z: np.ndarray) -> np.ndarray:
        expo = self._log_activations(z)
        expo -= expo.max(axis=0, keepdims=True)  # normalisation is shift invariant
        psi = np.exp(expo)
        return psi / psi.sum(axis=0, keepdims=True)

    def _shape_term(self, z: np.ndarray) -> np.ndarray:
        """z * f(z), shape (T, D): the learned part of the forcing term."""
        return (z[None, :] * (self.weights_ @ self._normalized(z))).T

    # ------------------------------------------------------------------ fitting
    def fit(self, t: np.ndarray, x: np.ndarray) -> DMP:
        """Learn the forcing term from one demonstration ``x`` (T, D) sampled at ``t`` (T,)."""
        self._check_params()
        t = _as_time(t)
        x = _as_positions(x, t.size)
        if t.size < MIN_SAMPLES:
            raise ValueError(f"too few samples: need at least {MIN_SAMPLES}, got {t.size}")
        tr = t - t[0]
        tau = float(tr[-1])
        alpha, beta = float(self.alpha_z), self._beta_z
        mp_mode = self.formulation == "movement_primitives"

        if mp_mode:
            # movement_primitives: unit-step gradients divided by the gradient of time, final
            # velocity and acceleration pinned to zero (the demo is assumed to end at rest).
            dt = np.gradient(t)
            xd = np.gradient(x, axis=0) / dt[:, None]
            xd[-1] = 0.0
            xdd = np.gradient(xd, axis=0) / dt[:, None]
            xdd[-1] = 0.0
        else:
            xd = np.gradient(x, t, axis=0, edge_order=2)
            xdd = np.gradient(xd, t, axis=0, edge_order=2)

        x0, g = x[0].copy(), x[-1].copy()
        amplitude = g - x0
        extent = motion_extent(x)
        self.centers_, self.widths_ = self._make_basis()
        z = self._phase(tr, tau)
        forces = tau**2 * xdd - alpha * (beta * (g - x) - tau * xd)

        guarded = np.zeros(x.shape[1], dtype=bool)
        self.gate_weights_ = None
        if self.formulation == "robust":
            chord2 = float(amplitude @ amplitude)
            if self.gate == "learned" and chord2 > (self.amplitude_tol * extent) ** 2:
                # Moving spring target r = x0 + A * w(t) whose critically damped response is
                # x0 + A * s(t), s = demo progress along the chord: w = s + (a tau s' +
                # tau^2 s'') / K.  The gate is 1 - w, represented like the forcing term.
                s, sd, sdd = ((v - x0 if i == 0 else v) @ amplitude / chord2
                              for i, v in enumerate((x, xd, xdd)))
                w = s + (alpha * tau * sd + tau**2 * sdd) / (alpha * beta)
                self.gate_weights_ = self._lwr(z, tr, (1.0 - w)[:, None])[0]
            # Fitting f against the *fitted* gate lets f absorb the gate's fit error.
            target = forces / (alpha * beta) + np.outer(self._gate(tr, tau), amplitude)
        elif self.formulation == "ijspeert":
            guarded = np.abs(amplitude) < self.amplitude_tol * max(extent, np.finfo(float).tiny)
            scale = np.where(guarded, 1.0, amplitude)
            target = forces / scale
        else:
            target = forces

        if mp_mode:
            design = z[None, :] * self._normalized(z)  # (n_basis, T)
            lam = self._regularization
            if lam > 0:
                gram = design @ design.T + lam * np.eye(self.n_basis)
                weights = np.linalg.solve(gram, design @ target).T
            else:
                weights = np.linalg.lstsq(design.T, target, rcond=None)[0].T
        else:
            weights = self._lwr(z, tr, target)

        self.weights_ = weights
        self.x0_ = x0
        self.goal_ = g
        self.amplitude_ = amplitude
        self.guarded_axes_ = guarded
        self.duration_ = tau
        self.dt_ = tau / (t.size - 1)
        self.n_dims_ = x.shape[1]
        return self

    def _lwr(self, z: np.ndarray, tr: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Locally weighted regression of target (T, D) ~ z * w_i per kernel -> (D, n_basis).

        One weighted least-squares problem per basis function, weighted by the kernel and by
        the sample's share of time, so non-uniform sampling does not bias the fit.
        """
        psi = np.exp(self._log_activations(z))  # (n_basis, T)
        q = np.gradient(tr)
        num = (psi * (q * z)[None, :]) @ target  # (n_basis, D)
        den = psi @ (q * z**2) + self._regularization
        return (num / den[:, None]).T

    def _gate(self, t: np.ndarray, tau: float) -> np.ndarray:
        """Goal-offset gate of the robust formulation: 1 at the start, -> 0 with the phase."""
        if getattr(self, "gate_weights_", None) is None:
            return np.exp(-self._alpha_g * np.asarray(t, dtype=float) / tau)
        z = self._phase(t, tau)
        return z * (self.gate_weights_ @ self._normalized(z))

    # ------------------------------------------------------------------ rollout
    def _check_fitted(self) -> None:
        if not hasattr(self, "weights_"):
            raise ValueError("this DMP is not fitted yet; call fit(t, x) before rollout")

    def _forcing(self, t: np.ndarray, tau: float, x0: np.ndarray, g: np.ndarray) -> np.ndarray:
        """Total forcing F(t) of the transformation system, shape (T, D)."""
        z = self._phase(t, tau)
        shape = self._shape_term(z)
        if self.formulation == "robust":
            k = self.alpha_z * self._beta_z
            return k * (shape - np.outer(self._gate(t, tau), g - x0))
        if self.formulation == "ijspeert":
            new = g - x0
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(self.guarded_axes_, 1.0, new / self.amplitude_)
            scale = np.where(
                self.guarded_axes_, 1.0, self.amplitude_ * np.clip(ratio, -self.max_scale,
                                                                   self.max_scale)
            )
            return shape * scale[None, :]
        return shape

    def rollout_states(
        self,
        x0: np.ndarray | None = None,
        goal: np.ndarray | None = None,
        duration: float | None = None,
        dt: float | None = None,
        run_time: float | None = None,
    ) -> DMPTrajectory:
        """Integrate from rest at ``x0`` towards ``goal``; return positions and derivatives.

        ``duration`` (tau) sets the speed (default: the demonstration's); ``run_time``
        (default ``duration``) how long to integrate; ``dt`` the output sample period
        (default: the demonstration's), rounded so that whole steps span ``run_time``.
        Integration uses internal steps of at most ``int_dt``.
        """
        self._check_fitted()
        x0 = self.x0_ if x0 is None else _as_point(x0, self.n_dims_, "x0")
        g = self.goal_ if goal is None else _as_point(goal, self.n_dims_, "goal")
        tau = self.duration_ if duration is None else float(duration)
        dt = self.dt_ if dt is None else float(dt)
        run = tau if run_time is None else float(run_time)
        for name, value in (("duration", tau), ("dt", dt), ("run_time", run)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive and finite, got {value}")

        n_out = max(1, int(round(run / dt)))
        dt_out = run / n_out
        n_sub = max(1, int(math.ceil(dt_out / self.int_dt - 1e-9)))
        h = dt_out / n_sub
        n_steps = n_out * n_sub
        alpha, beta = float(self.alpha_z), self._beta_z
        kp, kd = alpha * beta / tau**2, alpha / tau  # stiffness and damping per unit mass

        def deriv(state: np.ndarray, u: np.ndarray) -> np.ndarray:
            return np.stack([state[1], -kp * state[0] - kd * state[1] + u])

        # The system is linear with a time-only input u(t) = (K g + F(t)) / tau^2, so one step
        # of the integrator is state' = M @ state + sum_j G_j * u_j.  Derive M and G_j by
        # applying the step to unit vectors, then run the recurrence on precomputed inputs.
        if self.formulation == "movement_primitives":

            def step(state: np.ndarray, u1: np.ndarray) -> np.ndarray:
                v = state[1] + h * (-kp * state[0] - kd * state[1] + u1)
                return np.stack([state[0] + h * v, v])

            eye = np.eye(2)[:, :, None]
            m = np.column_stack([step(eye[i], np.zeros(1))[:, 0] for i in range(2)])
            g1 = step(np.zeros((2, 1)), np.ones(1))[:, 0]
            t_in = np.arange(1, n_steps + 1) * h  # phase at the end of each internal step
            u_end = (alpha * beta * g + self._forcing(t_in, tau, x0, g)) / tau**2
            drive = g1[None, :, None] * u_end[:, None, :]
        else:

            def step4(state: np.ndarray, u0: np.ndarray, um: np.ndarray, u1: np.ndarray):
                k1 = deriv(state, u0)
                k2 = deriv(state + 0.5 * h * k1, um)
                k3 = deriv(state + 0.5 * h * k2, um)
                k4 = deriv(state + h * k3, u1)
                return state + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

            zero, one = np.zeros(1), np.ones(1)
            eye = np.eye(2)[:, :, None]
            m = np.column_stack([step4(eye[i], zero, zero, zero)[:, 0] for i in range(2)])
            gs = [step4(np.zeros((2, 1)), *(one if j == i else zero for j in range(3)))[:, 0]
                  for i in range(3)]
            t_half = np.arange(2 * n_steps + 1) * (0.5 * h)
            u = (alpha * beta * g + self._forcing(t_half, tau, x0, g)) / tau**2
            drive = (gs[0][None, :, None] * u[0:-1:2][:, None, :]
                     + gs[1][None, :, None] * u[1::2][:, None, :]
                     + gs[2][None, :, None] * u[2::2][:, None, :])

        out = np.empty((n_out + 1, 2, self.n_dims_))
        state = np.stack([x0, np.zeros(self.n_dims_)])
        out[0] = state
        for j in range(n_steps):
            state = m @ state + drive[j]
            if (j + 1) % n_sub == 0:
                out[(j + 1) // n_sub] = state
        t_out = np.arange(n_out + 1) * dt_out
        pos, vel = out[:, 0], out[:, 1]
        u_out = (alpha * beta * g + self._forcing(t_out, tau, x0, g)) / tau**2
        acc = -kp * pos - kd * vel + u_out
        return DMPTrajectory(t_out, pos, vel, acc)

    def rollout(
        self,
        x0: np.ndarray | None = None,
        goal: np.ndarray | None = None,
        duration: float | None = None,
        dt: float | None = None,
        run_time: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Positions (T, D) at times (T,) from ``x0`` to ``goal``; see :meth:`rollout_states`."""
        traj = self.rollout_states(x0, goal, duration=duration, dt=dt, run_time=run_time)
        return traj.t, traj.x
