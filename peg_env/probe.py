"""One quasi-static contact probe and the repositioning moves between probes.

A probe descends along the insertion axis (-z) with constant reference velocity under the GAC
(paper Eq. 1) until the tared wrench is quasi-steady, the peg is inserted, or a time cap is hit.
Quasi-steady means: in contact (|Fz| above a threshold) for at least `settle_time_constants`
GAC time constants (1-γ)/(K_a K_z) (so sensor noise cannot fake an early convergence), and, over
the last
`convergence_window_s`, the mean wrench of the newer half of the window differs from the older
half's by at most `force_tolerance_n` per force and `torque_tolerance_nm` per moment component.
The probe then reports the window's mean wrench. Because the GAC approaches its fixed point
exponentially with time constant f/(v K_z), a drift below tolerance over half a window bounds
the remaining error to roughly tolerance × time constant / (window / 2).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .config import PegInHoleConfig
from .controllers import GeneralizedAccommodationController, StiffnessFollower
from .physics import PegPhysics
from .sensor import WrenchSensor


@dataclass
class ProbeResult:
    """Outcome of one probe; `wrench` is the tared reading at its end (N, N·m)."""

    wrench: NDArray[np.float64]
    converged: bool
    inserted: bool
    peak_force_n: float
    duration_s: float
    trace: dict[str, NDArray[np.float64]] | None = field(default=None, repr=False)


class ConvergenceMonitor:
    """Sliding-window test of quasi-steadiness, and the window-mean wrench it certifies.

    Converged when in contact and the means of the window's older and newer halves differ by at
    most the tolerance on every component. Comparing half-window means rather than the raw
    spread keeps the test meaningful when flat-on-flat contact makes the load split over the
    contact points flicker from tick to tick (statically indeterminate), and when the sensor is
    noisy; the reported quasi-static wrench is the window mean for the same reason.
    """

    def __init__(self, window_samples: int, force_tol_n: float, torque_tol_nm: float,
                 min_contact_force_n: float, min_contact_samples: int = 0) -> None:
        self.half = max(2, window_samples // 2)
        self.buffer = np.zeros((2 * self.half, 6))
        self.tolerance = np.array([force_tol_n] * 3 + [torque_tol_nm] * 3)
        self.min_contact_force_n = min_contact_force_n
        self.min_contact_samples = min_contact_samples
        self.count = 0
        self.contact_samples = 0

    def reset(self) -> None:
        self.count = 0
        self.contact_samples = 0

    @property
    def full(self) -> bool:
        return self.count >= self.buffer.shape[0]

    def _halves(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        ordered = np.roll(self.buffer, -(self.count % self.buffer.shape[0]), axis=0)
        return ordered[:self.half].mean(axis=0), ordered[self.half:].mean(axis=0)

    def mean(self) -> NDArray[np.float64]:
        """Mean wrench over the window (valid once `full`)."""
        return self.buffer.mean(axis=0)

    def update(self, wrench: NDArray[np.float64]) -> bool:
        """Add one sample; True once the window is full, in contact and settled."""
        self.buffer[self.count % self.buffer.shape[0]] = wrench
        self.count += 1
        if self.contact_samples or abs(wrench[2]) >= self.min_contact_force_n:
            self.contact_samples += 1
        if not self.full or self.contact_samples < self.min_contact_samples:
            return False
        older, newer = self._halves()
        if abs(newer[2]) < self.min_contact_force_n:
            return False
        return bool(np.all(np.abs(newer - older) <= self.tolerance))


def gac_steady_force_n(config: PegInHoleConfig) -> float:
    """Closed-form converged contact force of a blocked GAC probe, v(1-γ)/K_a (N)."""
    gac = config.gac
    return gac.approach_speed_m_per_s * (1.0 - gac.gamma) / gac.accommodation_gain_m_per_n_s


def gac_time_constant_s(config: PegInHoleConfig) -> float:
    """Time constant of the blocked GAC loop on the approach axis, (1-γ)/(K_a K_z): the
    force's approach to v(1-γ)/K_a is exponential with it, whatever the velocity."""
    gac = config.gac
    return (1.0 - gac.gamma) / (gac.accommodation_gain_m_per_n_s
                                * config.wrist.stiffness_n_per_m[2])


def noise_aware_tolerances(config: PegInHoleConfig, window: int) -> tuple[float, float]:
    """Drift tolerances, raised to three standard errors of a half-window mean difference when
    the sensor is noisy: with white noise of std σ on each sample, the difference of two means
    of n/2 samples has std σ·sqrt(4/n), and a fixed tighter bound would never be met."""
    p, s = config.probe, config.sensor
    factor = 3.0 * np.sqrt(4.0 / window)
    return (max(p.force_tolerance_n, factor * s.force_noise_std_n),
            max(p.torque_tolerance_nm, factor * s.torque_noise_std_nm))


class Prober:
    """Runs probes and moves on a `PegPhysics`, reading the wrench through a `WrenchSensor`."""

    def __init__(self, config: PegInHoleConfig, physics: PegPhysics, sensor: WrenchSensor) -> None:
        self.config = config
        self.physics = physics
        self.sensor = sensor
        self.dt = config.wrist.control_dt_s
        gac = config.gac
        gain = gac.accommodation_gain_m_per_n_s
        self.gac_gain = np.array([gain, gain, gain] if gac.all_axes else [0.0, 0.0, gain])
        p = config.probe
        window = max(5, round(p.convergence_window_s / self.dt))
        force_tol, torque_tol = noise_aware_tolerances(config, window)
        settle = p.settle_time_constants * gac_time_constant_s(config) / self.dt
        self.monitor = ConvergenceMonitor(window, force_tol, torque_tol, p.min_contact_force_n,
                                          int(np.ceil(settle)))
        self.insertion_z = -config.episode.insertion_depth_m
        self.commanded = np.zeros(6)

    def read(self, rng: np.random.Generator) -> NDArray[np.float64]:
        return self.sensor.read(self.physics.raw_wrench(), rng)

    def inserted(self) -> bool:
        return self.physics.peg_tip_z() <= self.insertion_z

    def move_to(self, target: NDArray[np.float64], rng: np.random.Generator) -> float:
        """Ramp the commanded pose linearly to `target` at the move speed, then dwell.

        Returns the peak contact force seen (N), so a move that scrapes the hole is not hidden.
        """
        p = self.config.probe
        start = self.commanded.copy()
        distance = float(np.linalg.norm(target[:3] - start[:3]))
        ticks = max(1, int(np.ceil(distance / (p.move_speed_m_per_s * self.dt))))
        ticks += round(p.settle_time_s / self.dt)
        peak = 0.0
        for k in range(1, ticks + 1):
            self.commanded = start + (target - start) * min(1.0, k * p.move_speed_m_per_s
                                                            * self.dt / max(distance, 1e-12))
            self.physics.command(self.commanded)
            self.physics.tick()
            peak = max(peak, float(np.linalg.norm(self.read(rng)[:3])))
        self.commanded = target.copy()
        self.physics.check()
        return peak

    def follow(self, path_xyz: NDArray[np.float64]) -> int:
        """Command one position per control tick (rotation held at zero); returns the number
        of ticks with the peg in contact, which a clean approach keeps at zero."""
        contact_ticks = 0
        for point in path_xyz:
            self.commanded[:3] = point
            self.commanded[3:] = 0.0
            self.physics.command(self.commanded)
            self.physics.tick()
            contact_ticks += self.physics.peg_contacts() > 0
        self.physics.check()
        return contact_ticks

    def probe(self, rng: np.random.Generator, controller: str = "gac",
              duration_s: float | None = None, record: bool = False) -> ProbeResult:
        """Descend under the GAC (or the plain stiffness follower, for comparison).

        With `duration_s` the probe runs exactly that long (no early stop on convergence),
        which the convergence plots and the follower contrast need.
        """
        cfg = self.config
        step = np.array([0.0, 0.0, -cfg.gac.approach_speed_m_per_s * self.dt])
        law: GeneralizedAccommodationController | StiffnessFollower
        if controller == "gac":
            law = GeneralizedAccommodationController(cfg.gac.gamma, self.gac_gain, self.dt)
        elif controller == "stiffness":
            law = StiffnessFollower()
        else:
            raise ValueError(f"controller must be 'gac' or 'stiffness', got {controller!r}")
        law.reset(self.commanded[:3])
        self.law = law  # kept so a spiral search can continue the same controller
        self.monitor.reset()
        limit_s = cfg.probe.timeout_s if duration_s is None else duration_s
        ticks = max(1, round(limit_s / self.dt))
        t0 = self.physics.time_s
        trace = _Trace(ticks) if record else None
        wrench = self.read(rng)
        peak = float(np.linalg.norm(wrench[:3]))
        converged = inserted = False
        for _ in range(ticks):
            self.commanded[:3] = law.update(step, wrench[:3])
            self.physics.command(self.commanded)
            self.physics.tick()
            wrench = self.read(rng)
            peak = max(peak, float(np.linalg.norm(wrench[:3])))
            if trace is not None:
                trace.add(self.physics.time_s - t0, wrench, self.commanded[2],
                          self.physics.peg_tip_z())
            converged = self.monitor.update(wrench)
            inserted = self.inserted()
            if duration_s is None and (converged or inserted):
                break
        self.physics.check()
        quasi_static = self.monitor.mean() if self.monitor.full and not inserted else wrench
        return ProbeResult(wrench=quasi_static, converged=converged, inserted=inserted,
                           peak_force_n=peak, duration_s=self.physics.time_s - t0,
                           trace=trace.arrays() if trace is not None else None)


    def spiral(self, rng: np.random.Generator, pitch_m: float, speed_m_per_s: float,
               max_radius_m: float, timeout_s: float) -> ProbeResult:
        """Spiral search, the industrial baseline: after a GAC probe has settled on the
        surface, slide the commanded position along an Archimedean spiral r = pitch·θ/2π
        around the contact point at constant path speed, the GAC still holding the contact
        force, until the peg drops in, the spiral passes `max_radius_m`, the commanded position
        is further than `episode.divergence_limit_m` from the true hole, or `timeout_s`.

        Once the peg tip has dropped below the surface by a quarter of the insertion depth
        the lateral motion stops and the GAC finishes the descent.
        """
        if pitch_m <= 0 or speed_m_per_s <= 0 or max_radius_m <= 0:
            raise ValueError("pitch, speed and max radius must be > 0")
        start_time = self.physics.time_s
        first = self.probe(rng)
        if first.inserted or not first.converged:
            return first
        law = self.law
        step = np.array([0.0, 0.0, -self.config.gac.approach_speed_m_per_s * self.dt])
        centre = self.commanded[:2].copy()
        b = pitch_m / (2 * np.pi)
        theta = 0.0
        peak = first.peak_force_n
        dropping_z = 0.25 * self.insertion_z
        divergence_limit = self.config.episode.divergence_limit_m
        wrench = first.wrench
        sliding, inserted = True, False
        for _ in range(max(1, round(timeout_s / self.dt))):
            if sliding:
                radius = b * theta
                theta += speed_m_per_s * self.dt / np.hypot(radius, b)
                radius = b * theta
                self.commanded[:2] = centre + radius * np.array([np.cos(theta), np.sin(theta)])
                if radius > max_radius_m or np.linalg.norm(
                        self.commanded[:2] - self.physics.hole_xy()) > divergence_limit:
                    break
            self.commanded[:3] = np.r_[self.commanded[:2], law.update(step, wrench[:3])[2]]
            law.commanded_[:2] = self.commanded[:2]
            self.physics.command(self.commanded)
            self.physics.tick()
            wrench = self.read(rng)
            peak = max(peak, float(np.linalg.norm(wrench[:3])))
            tip = self.physics.peg_tip_z()
            sliding = sliding and tip > dropping_z
            if tip <= self.insertion_z:
                inserted = True
                break
        self.physics.check()
        return ProbeResult(wrench=wrench, converged=first.converged, inserted=inserted,
                           peak_force_n=peak, duration_s=self.physics.time_s - start_time)


class _Trace:
    """Preallocated per-tick record of a probe."""

    def __init__(self, capacity: int) -> None:
        self.time = np.zeros(capacity)
        self.wrench = np.zeros((capacity, 6))
        self.commanded_z = np.zeros(capacity)
        self.tip_z = np.zeros(capacity)
        self.n = 0

    def add(self, t: float, wrench: NDArray[np.float64], commanded_z: float,
            tip_z: float) -> None:
        i = self.n
        self.time[i], self.wrench[i] = t, wrench
        self.commanded_z[i], self.tip_z[i] = commanded_z, tip_z
        self.n += 1

    def arrays(self) -> dict[str, NDArray[np.float64]]:
        n = self.n
        return {"time_s": self.time[:n], "wrench": self.wrench[:n],
                "commanded_z_m": self.commanded_z[:n], "tip_z_m": self.tip_z[:n]}
