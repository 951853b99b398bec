"""Wrist force/torque sensor model: tare, seeded Gaussian noise, a drifting bias, quantisation
to the sensor's resolution, first-order low-pass filter.

Pure numpy. The raw reading comes from MuJoCo's force/torque sensors (the force the flange
exerts on the peg); this class turns it into what a tared industrial sensor reports: the wrench
the environment exerts on the peg, with the tool's weight removed as a real sensor's bias is.
Per sample: tared wrench + white noise + bias drift (a random walk started at the tare, so the
tare removes the bias present then but not what it drifts afterwards), quantised to the
resolution (the converter's step), then low-pass filtered.

A sensor with its own output rate (`sample_rate_hz` > 0, e.g. the Robotiq FT 300's 100 Hz
stream) takes a sample only at its instants t_tare + k / rate, and every read in between returns
the last sample: the zero-order hold a faster control loop sees. The simulator knows the wrench
at control ticks only, so a sample is the wrench of the first tick at or after its instant (a
delay of at most one tick). The chain above then runs once per sensor sample, with the sample
period as its time step (drift, filter).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from .config import SensorConfig

WRENCH_LABELS = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")  # the sensor's components, in wrench order


class WrenchSensor:
    """Tared, optionally noisy and filtered 6-D wrench [Fx, Fy, Fz (N), Mx, My, Mz (N·m)]."""

    def __init__(self, force_noise_std_n: float, torque_noise_std_nm: float,
                 lowpass_cutoff_hz: float, sample_dt_s: float,
                 force_drift_n_per_sqrt_s: float = 0.0, torque_drift_nm_per_sqrt_s: float = 0.0,
                 force_resolution_n: float = 0.0, torque_resolution_nm: float = 0.0,
                 noise_std: Sequence[float] | None = None, sample_rate_hz: float = 0.0) -> None:
        """`sample_dt_s` is the read (control) period; with `sample_rate_hz` > 0 the sensor's
        own period 1/rate replaces it as the chain's time step. `noise_std` (6 values) overrides
        the per-component noise built from the two scalars."""
        self.noise_std = (np.array([force_noise_std_n] * 3 + [torque_noise_std_nm] * 3)
                          if noise_std is None else np.array(noise_std, dtype=float))
        self.sample_period_s = 1.0 / sample_rate_hz if sample_rate_hz > 0 else 0.0
        if self.sample_period_s > 0:
            sample_dt_s = self.sample_period_s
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
        self.tare_time_s_ = 0.0
        self.samples_ = 0  # sensor samples taken since the tare (held-sample mode)

    @classmethod
    def from_config(cls, sensor: SensorConfig, control_dt_s: float) -> WrenchSensor:
        """The sensor a `SensorConfig` describes, read every `control_dt_s`."""
        return cls(sensor.force_noise_std_n, sensor.torque_noise_std_nm,
                   sensor.lowpass_cutoff_hz, control_dt_s, sensor.force_drift_n_per_sqrt_s,
                   sensor.torque_drift_nm_per_sqrt_s, sensor.force_resolution_n,
                   sensor.torque_resolution_nm, noise_std=sensor.noise_std(),
                   sample_rate_hz=sensor.sample_rate_hz)

    def tare(self, raw_parent_on_peg: NDArray[np.float64], time_s: float = 0.0) -> None:
        """Take the current (free-space, at rest) reading as the bias and clear the filter;
        a held-sample sensor's sample instants start at `time_s` (s)."""
        self.bias_ = np.array(raw_parent_on_peg, dtype=float)
        self.filtered_ = np.zeros(6)
        self.drift_ = np.zeros(6)
        self.tare_time_s_ = float(time_s)
        self.samples_ = 0

    def read(self, raw_parent_on_peg: NDArray[np.float64], rng: np.random.Generator,
             time_s: float | None = None) -> NDArray[np.float64]:
        """What the sensor reports at `time_s` (s): without an own sample rate a new sample
        (below); with one, a new sample only once `time_s` has reached the next sample
        instant since the tare, else the last sample, held (draws no random numbers)."""
        if self.sample_period_s > 0:
            if time_s is None:
                raise ValueError("a sensor with its own sample rate needs the time of each read")
            # A small tolerance, so float sums of control ticks land on their sample instant.
            if self.samples_ and (time_s - self.tare_time_s_ + 1e-9
                                  < self.samples_ * self.sample_period_s):
                return self.filtered_.copy()
            self.samples_ = int((time_s - self.tare_time_s_ + 1e-9) // self.sample_period_s) + 1
        return self._sample(raw_parent_on_peg, rng)

    def _sample(self, raw_parent_on_peg: NDArray[np.float64],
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
