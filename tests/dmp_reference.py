"""DMP formulations that exist only to test peg_env.dmp, built on its DMPBase.

``IjspeertDMP``
    Ijspeert et al. (2013): ``F = z * f(z) * (g - x0)``, with f fitted to the demonstration
    divided by its own amplitude.  The rollout is then an exact per-axis affine image of the
    demonstration, which mirrors the shape when ``g - x0`` changes sign and flattens it when
    ``g - x0 -> 0``: the classic behaviour pih's :class:`peg_env.dmp.DMP` is shown to avoid.
    Guard: axes on which the demonstration amplitude is below ``amplitude_tol`` times the
    demonstration's extent are not scaled at all (otherwise the fit divides by ~0), and the
    per-rollout scale factor is clipped to ``+-max_scale``.

``MovementPrimitivesDMP``
    The conventions of the ``movement-primitives`` package (Fabisch): ``F = z * f(z)`` with no
    amplitude scaling and no goal-offset term, weights from one global ridge regression (least
    squares for ``regularization=0``), basis widths such that neighbours overlap at 0.8,
    derivatives by ``np.gradient`` with the final velocity/acceleration forced to zero, and
    semi-implicit Euler integration that evaluates the phase at the end of each internal step.
    It cross-checks the shared canonical system, basis and integration recurrence of
    :class:`peg_env.dmp.DMPBase` against that package.

Imported by the tests as ``dmp_reference``: tests/ has no ``__init__.py``, so pytest's default
(prepend) import mode puts tests/ on ``sys.path``.
"""

from __future__ import annotations

import numpy as np

from peg_env.dmp import DEFAULT_ALPHA_X, DMP, DMPBase, motion_extent

__all__ = ["FORMULATIONS", "IjspeertDMP", "MovementPrimitivesDMP"]


class IjspeertDMP(DMPBase):
    """``F = z * f(z) * (g - x0)`` (Ijspeert et al. 2013) with the guards of the module doc."""

    def __init__(
        self,
        n_basis: int = 50,
        alpha_z: float = 25.0,
        beta_z: float | None = None,
        alpha_x: float = DEFAULT_ALPHA_X,
        *,
        amplitude_tol: float = 0.05,
        max_scale: float = 10.0,
        overlap: float | None = None,
        regularization: float | None = None,
        int_dt: float = 1e-3,
    ) -> None:
        super().__init__(
            n_basis, alpha_z, beta_z, alpha_x,
            overlap=overlap, regularization=regularization, int_dt=int_dt,
        )
        self.amplitude_tol = amplitude_tol
        self.max_scale = max_scale

    def _forcing_target(
        self,
        tr: np.ndarray,
        z: np.ndarray,
        x: np.ndarray,
        xd: np.ndarray,
        xdd: np.ndarray,
        forces: np.ndarray,
    ) -> np.ndarray:
        amplitude = x[-1] - x[0]
        extent = motion_extent(x)
        guarded = np.abs(amplitude) < self.amplitude_tol * max(extent, np.finfo(float).tiny)
        self.guarded_axes_ = guarded
        return forces / np.where(guarded, 1.0, amplitude)

    def _forcing(self, t: np.ndarray, tau: float, x0: np.ndarray, g: np.ndarray) -> np.ndarray:
        shape = self._shape_term(self._phase(t, tau))
        new = g - x0
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(self.guarded_axes_, 1.0, new / self.amplitude_)
        scale = np.where(
            self.guarded_axes_, 1.0,
            self.amplitude_ * np.clip(ratio, -self.max_scale, self.max_scale),
        )
        return shape * scale[None, :]


class MovementPrimitivesDMP(DMPBase):
    """The ``movement-primitives`` package's discrete DMP, on DMPBase's machinery."""

    _default_overlap = 0.8
    _default_regularization = 0.0

    def _derivatives(self, t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # Unit-step gradients divided by the gradient of time, final velocity and acceleration
        # pinned to zero (the demo is assumed to end at rest).
        dt = np.gradient(t)
        xd = np.gradient(x, axis=0) / dt[:, None]
        xd[-1] = 0.0
        xdd = np.gradient(xd, axis=0) / dt[:, None]
        xdd[-1] = 0.0
        return xd, xdd

    def _forcing_target(
        self,
        tr: np.ndarray,
        z: np.ndarray,
        x: np.ndarray,
        xd: np.ndarray,
        xdd: np.ndarray,
        forces: np.ndarray,
    ) -> np.ndarray:
        return forces

    def _fit_weights(self, z: np.ndarray, tr: np.ndarray, target: np.ndarray) -> np.ndarray:
        """One global ridge regression (least squares without regularisation)."""
        design = z[None, :] * self._normalized(z)  # (n_basis, T)
        lam = self._regularization
        if lam > 0:
            gram = design @ design.T + lam * np.eye(self.n_basis)
            return np.linalg.solve(gram, design @ target).T
        return np.linalg.lstsq(design.T, target, rcond=None)[0].T

    def _forcing(self, t: np.ndarray, tau: float, x0: np.ndarray, g: np.ndarray) -> np.ndarray:
        return self._shape_term(self._phase(t, tau))

    def _input_grid(self, n_steps: int, h: float) -> tuple[np.ndarray, tuple[slice, ...]]:
        """Semi-implicit Euler: the input (phase) at the end of each internal step."""
        return np.arange(1, n_steps + 1) * h, (slice(None),)

    def _step(
        self, state: np.ndarray, u: tuple[np.ndarray, ...], h: float, kp: float, kd: float
    ) -> np.ndarray:
        (u1,) = u
        v = state[1] + h * (-kp * state[0] - kd * state[1] + u1)
        return np.stack([state[0] + h * v, v])


#: Formulation name -> class, for tests parametrised over all three.
FORMULATIONS: dict[str, type[DMPBase]] = {
    "robust": DMP,
    "ijspeert": IjspeertDMP,
    "movement_primitives": MovementPrimitivesDMP,
}
