"""Pure control laws of the probe: the paper's GAC and a plain stiffness reference follower.

No MuJoCo here, so the closed-form steady state f = v(1-γ)/K_a can be checked in milliseconds.
Sign convention: f is the contact force the environment exerts on the peg, which for a
stiffness-controlled wrist is f = K_s (x - x_c) at rest (paper, Section IV-A).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


class StiffnessFollower:
    """Commanded position follows the reference increments and ignores force.

    Under a reference that keeps advancing into an obstacle its contact force grows without bound
    (the contrast drawn in the paper's Fig. 3).
    """

    def __init__(self) -> None:
        self.commanded_: NDArray[np.float64] = np.zeros(0)

    def reset(self, commanded: ArrayLike) -> None:
        self.commanded_ = np.array(commanded, dtype=float)

    def update(self, reference_increment: ArrayLike, force: ArrayLike) -> NDArray[np.float64]:
        """One control tick: x_c[k] = x_c[k-1] + Δx_r[k]."""
        del force
        self.commanded_ = self.commanded_ + np.asarray(reference_increment, dtype=float)
        return self.commanded_


class GeneralizedAccommodationController:
    """Generalized accommodation controller, paper Eq. (1), in discrete time.

    x_c[k] = x_c[k-1] + Δx_r[k] + K_a dt Σ_{i<=k} γ^(k-i) f[i]

    The discounted force sum is kept recursively (s[k] = γ s[k-1] + f[k]). `gain_m_per_n_s` is
    K_a in SI continuous units; multiplying by the control period makes the per-tick gain, so that
    with Δx_r = v dt the steady state is f = -v (1-γ) / K_a whatever the control rate.
    Axes with zero gain behave as a plain stiffness follower.
    """

    def __init__(self, gamma: float, gain_m_per_n_s: ArrayLike, control_dt_s: float) -> None:
        if not 0.0 < gamma < 1.0:
            raise ValueError(f"gamma must lie in (0, 1), got {gamma}")
        gain = np.asarray(gain_m_per_n_s, dtype=float)
        if np.any(gain < 0) or not np.all(np.isfinite(gain)):
            raise ValueError(f"accommodation gain must be finite and >= 0, got {gain}")
        if control_dt_s <= 0:
            raise ValueError(f"control period must be > 0, got {control_dt_s}")
        self.gamma = gamma
        self.gain_m_per_n_s = gain
        self.control_dt_s = control_dt_s
        self.commanded_: NDArray[np.float64] = np.zeros(0)
        self.force_sum_: NDArray[np.float64] = np.zeros(0)

    def reset(self, commanded: ArrayLike) -> None:
        self.commanded_ = np.array(commanded, dtype=float)
        self.force_sum_ = np.zeros_like(self.commanded_)

    def update(self, reference_increment: ArrayLike, force: ArrayLike) -> NDArray[np.float64]:
        """One control tick with the latest force reading; returns the new commanded position."""
        self.force_sum_ = self.gamma * self.force_sum_ + np.asarray(force, dtype=float)
        self.commanded_ = (self.commanded_ + np.asarray(reference_increment, dtype=float)
                           + self.gain_m_per_n_s * self.control_dt_s * self.force_sum_)
        return self.commanded_

    def steady_state_force(self, velocity_m_per_s: ArrayLike) -> NDArray[np.float64]:
        """Closed form of the converged contact force for a constant reference velocity."""
        v = np.asarray(velocity_m_per_s, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.gain_m_per_n_s > 0,
                            -v * (1.0 - self.gamma) / self.gain_m_per_n_s, np.nan)
