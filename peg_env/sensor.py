"""Wrist force/torque sensor model: tare, seeded Gaussian noise, a drifting bias, quantisation
to the sensor's resolution, first-order low-pass filter.

Pure numpy. The raw reading comes from MuJoCo's force/torque sensors (the force the flange
exerts on the peg); this class turns it into what a tared industrial sensor reports: the wrench
the environment exerts on the peg, with the tool's weight removed as a real sensor's bias is.
Per sample: tared wrench + white noise + bias drift (a random walk started at the tare, so the
tare removes the bias present then but not what it drifts afterwards), quantised to the
resolution (the converter's step), then low-pass filtered.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray


class WrenchSensor:
    """Tared, optionally noisy and filtered 6-D wrench [Fx, Fy, Fz (N), Mx, My, Mz (N·m)]."""

    def __init__(self, force_noise_std_n: float, torque_noise_std_nm: float,
                 lowpass_cutoff_hz: float, sample_dt_s: float,
                 force_drift_n_per_sqrt_s: float = 0.0, torque_drift_nm_per_sqrt_s: float = 0.0,
                 force_resolution_n: float = 0.0, torque_resolution_nm: float = 0.0) -> None:
        self.noise_std = np.array([force_noise_std_n] * 3 + [torque_noise_std_nm] * 3)
        # Random-walk bias: each sample adds N(0, rate² dt), so its variance after t is rate² t.
        self.drift_step_std = np.array([force_drift_n_per_sqrt_s] * 3
                                       + [torque_drift_nm_per_sqrt_s] * 3) * math.sqrt(sample_dt_s)
        self.resolution = np.array([force_resolution_n] * 3 + [torque_resolution_nm] * 3)
        self._quantised = self.resolution > 0
        self._step = np.where(self._quantised, self.resolution, 1.0)
        self.drift_: NDArray[np.float64] = np.zeros(6)
        # Exact discretisation of a first-order lag: y += α (u - y), α = 1 - exp(-2π fc dt).
        self.alpha = (1.0 - math.exp(-2.0 * math.pi * lowpass_cutoff_hz * sample_dt_s)
                      if lowpass_cutoff_hz > 0 else 1.0)
        self.bias_: NDArray[np.float64] = np.zeros(6)
        self.filtered_: NDArray[np.float64] = np.zeros(6)

    def tare(self, raw_parent_on_peg: NDArray[np.float64]) -> None:
        """Take the current (free-space, at rest) reading as the bias and clear the filter."""
        self.bias_ = np.array(raw_parent_on_peg, dtype=float)
        self.filtered_ = np.zeros(6)
        self.drift_ = np.zeros(6)

    def read(self, raw_parent_on_peg: NDArray[np.float64],
             rng: np.random.Generator) -> NDArray[np.float64]:
        """One sample: environment-on-peg wrench = -(raw - bias), plus noise and the drifted
        bias, quantised, then filtered. Random numbers are drawn only for what is switched on
        (noise first, then the drift step), so a sensor without noise and drift draws none."""
        wrench = self.bias_ - raw_parent_on_peg
        if np.any(self.noise_std > 0):
            wrench = wrench + rng.normal(0.0, 1.0, 6) * self.noise_std
        if np.any(self.drift_step_std > 0):
            self.drift_ = self.drift_ + rng.normal(0.0, 1.0, 6) * self.drift_step_std
            wrench = wrench + self.drift_
        if np.any(self._quantised):
            wrench = np.where(self._quantised, np.round(wrench / self._step) * self._step, wrench)
        self.filtered_ = self.filtered_ + self.alpha * (wrench - self.filtered_)
        return self.filtered_.copy()
