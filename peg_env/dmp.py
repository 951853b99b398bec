"""Discrete dynamic movement primitives (DMPs) learned from a single demonstration.

Jha et al. learn one DMP per Cartesian component of the end-effector position from one
joystick demonstration and roll it out to a new start ``x0`` and goal ``g``.  :class:`DMPBase`
holds what every formulation shares: the time-scaled, critically damped transformation system

    tau^2 xdd = alpha_z * (beta_z * (g - x) - tau * xd) + F(t),

the canonical phase ``z(t) = exp(-alpha_x * t / tau)``, normalised Gaussian basis functions in
``z`` (centres equally spaced in *time*), the fit of the learned shape ``z * f(z)`` and the
rollout.  By default weights are fitted by locally weighted regression (one weighted
least-squares problem per basis function) and rollouts integrate with classical RK4.  The
forcing term depends only on time, so the integration is a fixed linear recurrence driven by a
precomputed input, which keeps rollouts fast enough for planning loops.

A formulation is a subclass that says how the forcing term F depends on the goal: it turns the
demonstration's forces into the regression target of ``z * f(z)`` (:meth:`DMPBase._forcing_target`)
and builds F for a rollout (:meth:`DMPBase._forcing`); it may also override the demonstration's
derivatives, the regression or the integration step.

:class:`DMP`, the formulation pih uses (the env's approach at reset), is Pastor/Hoffmann (2009)
style: ``F = K * (z * f(z) - (g - x0) * gate(t))`` with ``K = alpha_z * beta_z``, i.e. a spring
towards the moving target ``x0 + (g - x0) * (1 - gate(t))`` plus a learned shape ``z * f(z)`` in
metres that is *not* multiplied by ``g - x0``.  A goal level with the start on some axis, or on
the other side of it, therefore neither flattens nor mirrors the demonstrated shape.  Pastor et
al. gate with the phase ``z``; that blends a goal change in with a profile unrelated to the
demonstration and leaves ~2.5 % of the goal displacement un-converged at ``t = tau``.  By default
(``gate="learned"``) the gate is instead fitted (same basis, ``gate = z * h(z)``) so that the
spring alone would carry the end-effector along the chord start->goal with the demonstration's
own progress profile; ``f`` then only holds the demonstrated deviation from that chord (the
bow).  A rollout to a new start/goal is thus "new chord, demonstrated timing, demonstrated bow"
and still ends at rest on the goal.  ``gate="exponential"`` uses ``exp(-alpha_g * t / tau)``;
with ``alpha_g = alpha_x`` this is exactly Pastor et al. (2009).  If the demonstration returns
to its start (no chord) the exponential gate is used.  This formulation is pih's because
approach goals (hole positions) change on all axes, including axes on which the demonstration
barely moved.

Two more formulations exist only to test this one and live with the tests
(``tests/dmp_reference.py``): Ijspeert et al. (2013), ``F = z * f(z) * (g - x0)``, which mirrors
or flattens the shape when ``g - x0`` changes sign or vanishes (the baseline the robust
formulation is compared against), and the conventions of the ``movement-primitives`` package,
to cross-check the shared machinery against that package.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

__all__ = [
    "DMP",
    "DMPBase",
    "DMPTrajectory",
    "DEFAULT_ALPHA_X",
    "GATES",
    "MIN_SAMPLES",
    "shape_error",
    "motion_extent",
]

GATES = ("learned", "exponential")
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


class DMPBase(ABC):
    """One discrete DMP per dimension, fitted to a single demonstration (see module doc).

    Subclasses define the formulation: :meth:`_forcing_target` and :meth:`_forcing`, and where
    needed :meth:`_derivatives`, :meth:`_fit_weights`, :meth:`_step` / :meth:`_input_grid`
    and the defaults ``_default_overlap`` / ``_default_regularization``.

    Parameters
    ----------
    n_basis:
        Gaussian basis functions per dimension.
    alpha_z, beta_z:
        Transformation-system gains; ``beta_z = alpha_z / 4`` (default) is critically damped.
    alpha_x:
        Canonical-system decay; the default makes the phase 0.01 at ``t = duration``.
    overlap:
        Value a basis function takes at its neighbour's centre; sets the widths.  Default
        ``_default_overlap`` (0.2 for locally weighted regression: local kernels have less bias).
    regularization:
        Ridge term.  Default ``_default_regularization`` (1e-10 for LWR: keeps empty kernels
        finite).
    int_dt:
        Largest internal integration step in seconds; output samples are every ``dt``.
    """

    _default_overlap = 0.2
    _default_regularization = 1e-10

    def __init__(
        self,
        n_basis: int = 50,
        alpha_z: float = 25.0,
        beta_z: float | None = None,
        alpha_x: float = DEFAULT_ALPHA_X,
        *,
        overlap: float | None = None,
        regularization: float | None = None,
        int_dt: float = 1e-3,
    ) -> None:
        self.n_basis = n_basis
        self.alpha_z = alpha_z
        self.beta_z = beta_z
        self.alpha_x = alpha_x
        self.overlap = overlap
        self.regularization = regularization
        self.int_dt = int_dt

    # ------------------------------------------------------------------ parameters
    def _check_params(self) -> None:
        if int(self.n_basis) != self.n_basis or self.n_basis < 2:
            raise ValueError(f"n_basis must be an integer >= 2, got {self.n_basis}")
        for name in ("alpha_z", "alpha_x", "int_dt"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive and finite, got {value}")
        if not 0.0 < self._overlap < 1.0:
            raise ValueError(f"overlap must lie in (0, 1), got {self._overlap}")
        if self._beta_z <= 0 or self._regularization < 0:
            raise ValueError("beta_z must be positive and regularization >= 0")

    @property
    def _beta_z(self) -> float:
        return self.alpha_z / 4.0 if self.beta_z is None else float(self.beta_z)

    @property
    def _overlap(self) -> float:
        return self._default_overlap if self.overlap is None else float(self.overlap)

    @property
    def _regularization(self) -> float:
        if self.regularization is None:
            return self._default_regularization
        return float(self.regularization)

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
    def fit(self, t: np.ndarray, x: np.ndarray) -> DMPBase:
        """Learn the forcing term from one demonstration ``x`` (T, D) sampled at ``t`` (T,)."""
        self._check_params()
        t = _as_time(t)
        x = _as_positions(x, t.size)
        if t.size < MIN_SAMPLES:
            raise ValueError(f"too few samples: need at least {MIN_SAMPLES}, got {t.size}")
        tr = t - t[0]
        tau = float(tr[-1])
        alpha, beta = float(self.alpha_z), self._beta_z
        xd, xdd = self._derivatives(t, x)
        x0, g = x[0].copy(), x[-1].copy()
        self.centers_, self.widths_ = self._make_basis()
        z = self._phase(tr, tau)
        forces = tau**2 * xdd - alpha * (beta * (g - x) - tau * xd)
        target = self._forcing_target(tr, z, x, xd, xdd, forces)
        self.weights_ = self._fit_weights(z, tr, target)
        self.x0_ = x0
        self.goal_ = g
        self.amplitude_ = g - x0
        self.duration_ = tau
        self.dt_ = tau / (t.size - 1)
        self.n_dims_ = x.shape[1]
        return self

    def _derivatives(self, t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Demonstrated velocity and acceleration (T, D): second-order central differences."""
        xd = np.gradient(x, t, axis=0, edge_order=2)
        xdd = np.gradient(xd, t, axis=0, edge_order=2)
        return xd, xdd

    @abstractmethod
    def _forcing_target(
        self,
        tr: np.ndarray,
        z: np.ndarray,
        x: np.ndarray,
        xd: np.ndarray,
        xdd: np.ndarray,
        forces: np.ndarray,
    ) -> np.ndarray:
        """Regression target (T, D) for the shape ``z * f(z)`` of the demonstration.

        ``tr`` are the demonstration's times from 0, ``z`` its phase, ``x, xd, xdd`` its
        positions and derivatives and ``forces`` the forcing term (T, D) that reproduces it
        exactly.  Goal-dependent terms the formulation learns (and :meth:`_forcing` needs) are
        stored on ``self`` here; ``centers_`` / ``widths_`` are already set.
        """

    def _fit_weights(self, z: np.ndarray, tr: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Weights (D, n_basis) such that ``z * f(z)`` fits ``target`` (T, D)."""
        return self._lwr(z, tr, target)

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

    # ------------------------------------------------------------------ rollout
    def _check_fitted(self) -> None:
        if not hasattr(self, "weights_"):
            raise ValueError("this DMP is not fitted yet; call fit(t, x) before rollout")

    @abstractmethod
    def _forcing(self, t: np.ndarray, tau: float, x0: np.ndarray, g: np.ndarray) -> np.ndarray:
        """Total forcing F(t) of the transformation system for a rollout, shape (T, D)."""

    def _input_grid(self, n_steps: int, h: float) -> tuple[np.ndarray, tuple[slice, ...]]:
        """Times at which the integrator samples its input, and per input of :meth:`_step` the
        slice of those times it takes at each of the ``n_steps`` internal steps of size ``h``.

        RK4: the input at the start, middle and end of each step, from one half-step grid.
        """
        t_half = np.arange(2 * n_steps + 1) * (0.5 * h)
        return t_half, (slice(0, -1, 2), slice(1, None, 2), slice(2, None, 2))

    def _step(
        self, state: np.ndarray, u: tuple[np.ndarray, ...], h: float, kp: float, kd: float
    ) -> np.ndarray:
        """One internal step of ``xdd = -kp x - kd xd + u`` for ``state = [x, xd]`` (2, D),
        given the input samples ``u`` of :meth:`_input_grid`: classical RK4."""

        def deriv(s: np.ndarray, ui: np.ndarray) -> np.ndarray:
            return np.stack([s[1], -kp * s[0] - kd * s[1] + ui])

        u0, um, u1 = u
        k1 = deriv(state, u0)
        k2 = deriv(state + 0.5 * h * k1, um)
        k3 = deriv(state + 0.5 * h * k2, um)
        k4 = deriv(state + h * k3, u1)
        return state + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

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

        # The system is linear with a time-only input u(t) = (K g + F(t)) / tau^2, so one step
        # of the integrator is state' = M @ state + sum_j G_j * u_j.  Derive M and G_j by
        # applying the step to unit vectors, then run the recurrence on precomputed inputs.
        t_in, picks = self._input_grid(n_steps, h)
        zero, one = np.zeros(1), np.ones(1)
        eye = np.eye(2)[:, :, None]
        m = np.column_stack(
            [self._step(eye[i], (zero,) * len(picks), h, kp, kd)[:, 0] for i in range(2)]
        )
        gains = [
            self._step(
                np.zeros((2, 1)), tuple(one if j == i else zero for j in range(len(picks))),
                h, kp, kd,
            )[:, 0]
            for i in range(len(picks))
        ]
        u = (alpha * beta * g + self._forcing(t_in, tau, x0, g)) / tau**2
        drive = gains[0][None, :, None] * u[picks[0]][:, None, :]
        for gain, pick in zip(gains[1:], picks[1:], strict=True):
            drive = drive + gain[None, :, None] * u[pick][:, None, :]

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


class DMP(DMPBase):
    """pih's DMP: goal-offset spring with a learned (or exponential) gate; see module doc.

    Parameters
    ----------
    n_basis, alpha_z, beta_z, alpha_x, overlap, regularization, int_dt:
        See :class:`DMPBase`.
    alpha_g:
        Decay of the exponential goal-offset gate (default ``alpha_z / 2``, the natural
        frequency, so that ~3e-4 of a goal change is left at ``t = tau``).
    gate:
        ``"learned"`` (default) or ``"exponential"`` goal-offset gate; see module doc.
    amplitude_tol:
        The gate is learned only if the demonstration's chord is longer than this fraction of
        its extent (otherwise there is no chord to follow and the exponential gate is used).

    Attributes set by ``fit``: ``centers_``, ``widths_``, ``weights_`` (D, n_basis),
    ``gate_weights_`` (n_basis,) or None for the exponential gate, ``x0_``, ``goal_``,
    ``amplitude_``, ``duration_``, ``dt_``, ``n_dims_``.
    """

    def __init__(
        self,
        n_basis: int = 50,
        alpha_z: float = 25.0,
        beta_z: float | None = None,
        alpha_x: float = DEFAULT_ALPHA_X,
        *,
        alpha_g: float | None = None,
        gate: str = "learned",
        amplitude_tol: float = 0.05,
        overlap: float | None = None,
        regularization: float | None = None,
        int_dt: float = 1e-3,
    ) -> None:
        super().__init__(
            n_basis, alpha_z, beta_z, alpha_x,
            overlap=overlap, regularization=regularization, int_dt=int_dt,
        )
        self.alpha_g = alpha_g
        self.gate = gate
        self.amplitude_tol = amplitude_tol

    def _check_params(self) -> None:
        if self.gate not in GATES:
            raise ValueError(f"gate must be one of {GATES}, got {self.gate!r}")
        super()._check_params()
        if self._alpha_g <= 0:
            raise ValueError(f"alpha_g must be positive, got {self._alpha_g}")

    @property
    def _alpha_g(self) -> float:
        return self.alpha_z / 2.0 if self.alpha_g is None else float(self.alpha_g)

    def _forcing_target(
        self,
        tr: np.ndarray,
        z: np.ndarray,
        x: np.ndarray,
        xd: np.ndarray,
        xdd: np.ndarray,
        forces: np.ndarray,
    ) -> np.ndarray:
        tau = float(tr[-1])
        alpha, beta = float(self.alpha_z), self._beta_z
        x0, amplitude = x[0], x[-1] - x[0]
        self.gate_weights_ = None
        chord2 = float(amplitude @ amplitude)
        if self.gate == "learned" and chord2 > (self.amplitude_tol * motion_extent(x)) ** 2:
            # Moving spring target r = x0 + A * w(t) whose critically damped response is
            # x0 + A * s(t), s = demo progress along the chord: w = s + (a tau s' +
            # tau^2 s'') / K.  The gate is 1 - w, represented like the forcing term.
            s, sd, sdd = ((v - x0 if i == 0 else v) @ amplitude / chord2
                          for i, v in enumerate((x, xd, xdd)))
            w = s + (alpha * tau * sd + tau**2 * sdd) / (alpha * beta)
            self.gate_weights_ = self._lwr(z, tr, (1.0 - w)[:, None])[0]
        # Fitting f against the *fitted* gate lets f absorb the gate's fit error.
        return forces / (alpha * beta) + np.outer(self._gate(tr, tau), amplitude)

    def _gate(self, t: np.ndarray, tau: float) -> np.ndarray:
        """Goal-offset gate: 1 at the start, -> 0 with the phase."""
        if getattr(self, "gate_weights_", None) is None:
            return np.exp(-self._alpha_g * np.asarray(t, dtype=float) / tau)
        z = self._phase(t, tau)
        return z * (self.gate_weights_ @ self._normalized(z))

    def _forcing(self, t: np.ndarray, tau: float, x0: np.ndarray, g: np.ndarray) -> np.ndarray:
        z = self._phase(t, tau)
        k = self.alpha_z * self._beta_z
        return k * (self._shape_term(z) - np.outer(self._gate(t, tau), g - x0))
