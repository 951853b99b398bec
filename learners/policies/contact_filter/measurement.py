"""The contact filter's measurement model: what one probe reads (`Reading`), how likely a
reading is under a hypothesis (robust and directional densities), and the few constants
the geometry cannot give, fitted from labelled probes (`ContactFilterModel`)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from learners.data.probe_sequences import POSE_SIZE
from learners.models.wrench_features import centre_of_pressure
from learners.policies.analytic import support_lever_m
from learners.policies.contact_filter.geometry import (
    Geometry,
    LeverTable,
    contact_model,
    tip_shift,
    variant_state,
)
from peg_env.atomic_io import write_text_atomic
from peg_env.config import PegInHoleConfig
from peg_env.scene import tilt_flange_shift

# The fit's version, in the sweep's model file name (a new fit is a new evaluation): 2 takes
# the training sensor's share out of the support's spreads (`support_sensor_std_m`); 3 reads a
# flat contact's direction at the reading's own precision (`direction_log_density`'s
# `measured_size`, with `LEVER_FLOOR_M`), and its model files say so
# (`direction_reads_measured_size_`; a file without the key is read as fit 2 read it). The
# `grasp_spread` option (a flat contact's spread growing with the grasp offset) is off by
# default until the table is run with it; a model fitted with it records its shares.
FIT_VERSION = 3
LEVER_FLOOR_M = 1e-6  # the flat lever's floor while the hole is under the face (fit 3; m)
# the grasp gains (along, across) of the stiff and the soft wrist when not fitted: the whole shift
UNFITTED_GRASP_GAIN = [[1.0, 1.0], [1.0, 1.0]]
SOFT_WRIST_NM_PER_RAD = 1000.0  # below this a wrist counts as soft (rotates under the moment)


def contact_turn_stiffness_nm_per_rad(config: PegInHoleConfig) -> float:
    """What the wrist's lateral springs add to its rotational stiffness when the peg turns
    about a contact that sticks (N·m/rad): the flange, L above the tip, must move L θ
    sideways, so k_x L². Why: fitted on the recipe's probes as an extra stiffness of
    0, 10, 25 or 50 N·m/rad, 25 (= k_x L² on the default wrist) scored the truth best
    (results/CONTACT_FILTER.md, the compliant contact)."""
    lateral = 0.5 * (config.wrist.stiffness_n_per_m[0] + config.wrist.stiffness_n_per_m[1])
    return lateral * config.geometry.peg_length_m ** 2


@dataclass(frozen=True)
class Reading:
    """One probe as the robot reads it: the tip's lateral move since the reset's commanded
    pose (measured flange x y minus it, m), the measured flange z (m), the support point from
    the wrench (m, relative to the sensor axis; NaN without contact) and inserted."""

    moved: NDArray[np.float64]
    flange_z: float
    support: NDArray[np.float64]
    inserted: bool
    force_n: float = 0.0
    tilt: tuple[float, float] = (0.0, 0.0)  # the wrist's tilt for this probe, rx ry (rad)


def read_probe(obs: NDArray[np.float32], reference_xy: NDArray[np.float64], lever_m: float,
               min_force_n: float = 1.0, tilt: tuple[float, float] = (0.0, 0.0)) -> Reading:
    """The reading of an observation with the pose appended (`episode.observe_pose`). `tilt`:
    the rocking probe's wrist tilt (rx, ry; rad, `episode.tilt_action`), which the robot
    commanded; `moved` is then the tool point's (the nominal tip's), the flange sitting
    `tilt_flange_shift` off it."""
    wrench = np.asarray(obs[:6], dtype=float)
    pose = np.asarray(obs[-POSE_SIZE:], dtype=float)
    support = (centre_of_pressure(wrench, lever_m)[0] if wrench[2] >= min_force_n
               else np.full(2, np.nan))
    moved = pose[3:5] - reference_xy
    if any(tilt):
        moved = moved - tilt_flange_shift(np.asarray(tilt, dtype=float), lever_m)
    return Reading(moved, float(pose[5]), support, False, float(wrench[2]),
                   (float(tilt[0]), float(tilt[1])))


def support_noise_m(config: PegInHoleConfig, force_n: float) -> float:
    """The support's noise scale for its direction (m): the sensor's share of the reported
    support's spread (`support_sensor_std_m`), with a floor of 5 µm. (Before the sensor was
    modelled per window it was a per-sample bound, 2.3 mm on the FT 300 at 5 N against the
    0.37 mm the probe's window mean shows: a kappa fitted under it was read at a fraction.)"""
    return max(float(support_sensor_std_m(config, force_n)), 5e-6)


def support_sensor_std_m(config: PegInHoleConfig, force_n: float | NDArray[np.float64]
                         ) -> float | NDArray[np.float64]:
    """Per-axis std of the support point a converged probe reports (m), from the sensor alone.

    The support is x = (-My - L Fx)/Fz (`centre_of_pressure`), so per sample its noise is
    hypot(σ_M, L σ_F)/Fz; the probe reports the mean over its convergence window, which holds
    window × rate independent samples (a sensor streaming slower than the control loop is read
    held: each of its samples counts once). Quantisation adds step²/12 per sample, averaged
    down only when noise dithers it. A low-pass filter keeps the mean's variance for windows
    much longer than its time constant, so it is not modelled. Why: the robot knows its
    sensor's figures, and a likelihood as wide as the training sensor's noise wastes a clean
    sensor's readings (soft-wrist 30/40 against 36/40 on a development set)."""
    s, lever = config.sensor, config.geometry.peg_length_m
    samples = max(1.0, config.probe.convergence_window_s
                  * (s.sample_rate_hz or config.wrist.control_rate_hz))
    noise = float(np.hypot(s.torque_noise_std_nm, lever * s.force_noise_std_n))
    step = float(np.hypot(s.torque_resolution_nm, lever * s.force_resolution_n))
    variance = noise ** 2 / samples + step ** 2 / 12 / (samples if noise > step else 1.0)
    return np.sqrt(variance) / np.maximum(force_n, 1e-3)


def direction_log_density(measured: NDArray[np.float64], predicted: NDArray[np.float64],
                           noise_m: float | NDArray[np.float64], kappa: float, outliers: float,
                           measured_size: bool = False) -> NDArray[np.float64]:
    """Log density of the support's direction: von Mises about the predicted direction,
    mixed with uniform outliers. Its concentration combines the model's own direction error
    (1/κ, in rad²) with the angle the sensor's noise turns a support of the predicted size
    by (noise²/size²): k = 1/(1/κ + noise²/size²). Why: a tiny support point still points the
    right way on a clean sensor (a soft wrist resting 8 mm off the hole reads 0.07 mm, toward
    the offset), while under a noisy one (the FT 300: 0.37 mm at 5 N) a 1 mm support's
    direction is worth k ≈ 7 whatever κ is, so κ is fitted as the model's own.

    `measured_size`: the noise's angle is taken from the larger of the predicted size and the
    measured one less the noise's share (E|m|² = s² + 2 noise²), and a hypothesis predicting
    no support at all reads no direction. Why: the angle noise turns a reading by depends on
    the support's true size, which a clear reading shows; the fitted flat-contact lever is 0
    where a soft wrist's support is 0.03-0.09 mm (8-10 mm off the hole, measured on a clean
    sensor; the recipe's sensor scatters it by 0.37 mm), so its clean direction was unread."""
    size_p = np.hypot(predicted[:, 0], predicted[:, 1])
    size_m = np.hypot(*np.atleast_2d(measured).T)
    cos = (predicted @ np.atleast_2d(measured).T)[:, 0] / np.maximum(size_m * size_p, 1e-15)
    size = size_p
    if measured_size:
        unbiased = np.sqrt(np.maximum(size_m ** 2 - 2.0 * np.asarray(noise_m) ** 2, 0.0))
        size = np.where(size_p > 1e-9, np.maximum(size_p, unbiased), 0.0)
    k = (1.0 / (1.0 / kappa + noise_m ** 2 / np.maximum(size, 1e-12) ** 2) if kappa > 0
         else np.zeros_like(size_p))
    # exp(k (cos - 1)) / (2π I0(k) e^-k): I0(k) e^-k ~ 1/sqrt(2π k) for large k
    scaled_i0 = np.where(k < 50, np.i0(np.minimum(k, 50)) * np.exp(-np.minimum(k, 50)),
                         1 / np.sqrt(2 * np.pi * np.maximum(k, 1e-12)))
    return np.log((1 - outliers) * np.exp(k * (cos - 1.0)) / (2 * np.pi * scaled_i0)
                  + outliers / (2 * np.pi))


class ContactFilterModel:
    """The measurement model's constants, fitted from labelled training probes (the recipe:
    `collect_sequences` on the randomized preset, then `fit`).

    Fitted (attributes ending in `_`): the flange's height over the predicted contact less L
    cos g (m; the contact's penetration), the robust spread of that height and of the support
    point (m), the fraction of outliers (probes the rigid model cannot explain: a peg partly
    in the bore, a soft wrist turned under the moment) and the relative face slope below which
    a contact counts as flat (`ContactPrediction.support`), chosen by likelihood on a grid.

    The support's spreads are the contact model's own error: the training sensor's share
    (`support_sensor_std_m`) is taken out in the fit, and the filter adds back the share of
    the sensor it runs with (`support_std_excludes_sensor_`; a model fitted before that
    distinction holds the total spread, and is used as it was).

    `grasp_spread` (off by default): also fit how a flat contact's support spread grows with
    the grasp offset, per wrist (`fit_grasp_spread`, `flat_grasp_spread_`); off, the shares
    are 0.

    `grasp_gain` (off by default): also fit how far a flat contact's support follows the
    tip's shift off the sensor axis (`fit_grasp_gain`, `grasp_gain_`, `support_shift`);
    off, it follows the whole shift.

    `compliant` (off by default): the contact model turns a soft wrist's face under the
    contact's moment (`compliant_support`, with the lateral springs' share
    `contact_turn_stiffness_nm_per_rad`), fitted with the labels' stiffness, and the filter
    infers the compliance (`compliant_contact_`; a file without the key reads as rigid).

    `reading_direction` (on by default, fit 3): the direction term, in the fit's choice of κ
    and in the filter, reads a support's direction at the reading's own precision
    (`direction_log_density(measured_size=True)`) and the flat lever never falls below
    `LEVER_FLOOR_M` while the hole is under the face (`direction_reads_measured_size_`).
    Off, the fit is fit 2's.

    `wrist_height` (off by default): the contact height's offset and spread fitted per wrist
    (`height_by_wrist_m_`, read by `height_offset_m` and `height_std_m` with each
    hypothesis' wrist flag). Why: a soft wrist turns the face under the contact's moment, so
    its contact sits lower and scatters more (on the recipe's 1,200 probes: stiff spread 1.2 µm,
    soft 8 µm, the soft offset 7 µm below the stiff), and one pooled spread is too tight for
    the one and too loose for the other. Off, both wrists read the pooled values."""

    def __init__(self, flat_slopes: tuple[float, ...] = (1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 3e-3),
                 outlier_sigmas: float = 4.0, knots: int = 15,
                 kappas: tuple[float, ...] = (0.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0,
                                               10000.0), grasp_spread: bool = False,
                 reading_direction: bool = True, grasp_gain: bool = False,
                 compliant: bool = False, wrist_height: bool = False) -> None:
        self.compliant = self.compliant_contact_ = compliant
        self.wrist_height = wrist_height
        self.height_by_wrist_m_: list[list[float]] | None = None
        self.grasp_gain = grasp_gain
        self.grasp_gain_ = [row[:] for row in UNFITTED_GRASP_GAIN]
        self.flat_slopes = flat_slopes
        self.reading_direction = reading_direction
        self.grasp_spread = grasp_spread
        self.kappas = kappas
        self.outlier_sigmas = outlier_sigmas
        self.knots = knots

    def height_offset_m(self, soft: NDArray[np.float64]) -> float | NDArray[np.float64]:
        """The contact height's fitted offset (m) for hypotheses whose wrist flag is `soft`
        (>= 0.5: turns under the moment): per wrist with `wrist_height`, else pooled."""
        if self.height_by_wrist_m_ is None:
            return self.height_offset_m_
        (stiff, _), (turned, _) = self.height_by_wrist_m_
        return _by_wrist(soft, stiff, turned)

    def height_std_m(self, soft: NDArray[np.float64]) -> float | NDArray[np.float64]:
        """The contact height's fitted spread (m), as `height_offset_m`."""
        if self.height_by_wrist_m_ is None:
            return self.height_std_m_
        (_, stiff), (_, turned) = self.height_by_wrist_m_
        return _by_wrist(soft, stiff, turned)

    @property
    def widest_height_std_m(self) -> float:
        """The largest of the contact height's spreads (m): the misfit test's, which must not
        call a reading unexplained that one wrist's spread explains."""
        if self.height_by_wrist_m_ is None:
            return self.height_std_m_
        return max(std for _, std in self.height_by_wrist_m_)

    def support_std_m(self, config: PegInHoleConfig, force_n: float | NDArray[np.float64],
                      flat: float | NDArray[np.float64] = 0.0,
                      flat_grasp_m: float | NDArray[np.float64] = 0.0
                      ) -> float | NDArray[np.float64]:
        """The support's spread (m) under `config`'s sensor at `force_n`: the model's own
        (`flat`: the share of the flat contact's, 0-1, widened by `flat_grasp_m`, the
        hypothesis' `flat_grasp_std_m`) with the sensor's added."""
        flat_own = np.hypot(self.flat_support_std_m_, flat_grasp_m)
        own = flat * flat_own + (1 - flat) * self.support_std_m_
        if not self.support_std_excludes_sensor_:
            return own
        return np.hypot(own, support_sensor_std_m(config, force_n))

    def flat_grasp_std_m(self, grasp_m: float | NDArray[np.float64],
                         soft: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
        """The flat contact's extra support spread (m) under a grasp offset of `grasp_m`: the
        fitted share per metre of offset, of the stiff wrist's or (`soft` >= 0.5) the soft
        one's. Why: a flat face's load split is statically indeterminate, and on a soft wrist
        that turns under the moment the grasp offset moves it by a share of the offset that
        the lever table does not hold (measured on the recipe: the residual grows to a median
        2.5 mm at offsets of 2.5-5 mm; 0.5 mm on a stiff wrist)."""
        share = _by_wrist(soft, *self.flat_grasp_spread_)
        return share * np.asarray(grasp_m)

    def support_shift(self, shift: NDArray[np.float64], u: NDArray[np.float64],
                      flat: NDArray[np.float64], soft: NDArray[np.float64]
                      ) -> NDArray[np.float64]:
        """The support's move (m) under the tip's `shift` off the sensor axis (`tip_shift`),
        for probes with the tip at `u` over the hole and a flat-contact share `flat` (0-1):
        on a flat contact, the shift's component along u scaled by the fitted gain
        `grasp_gain_[wrist][0]` and the component across it by `[1]` (1, 1 unfitted: the
        whole shift). Why: the wrist turns under the moment of a force off its axis, and a
        flat face's load then moves toward the axis (statically indeterminate, measured on a
        3 mm parallel offset: 0.83-0.99 of it along u, 0.69-0.84 across, at |u| = 2-12 mm;
        10x the rotational stiffness brings both to 0.96 or more). An edge contact is a
        point: the whole shift."""
        if self.grasp_gain_ == UNFITTED_GRASP_GAIN:
            return shift
        gains = _by_wrist(np.asarray(soft)[:, None], *self.grasp_gain_)
        along, across = _along_across(shift, u)
        flat = np.asarray(flat)[:, None]
        return shift + flat * ((gains[:, 0:1] - 1.0) * along + (gains[:, 1:2] - 1.0) * across)

    def levers(self, geometry: Geometry) -> LeverTable:
        """The fitted flat-contact lever table (fit 3: floored at `LEVER_FLOOR_M`)."""
        return LeverTable(geometry.peg_radius_m, geometry.hole_radius_m, d=self.lever_d_m_,
                          lever=self.lever_m_, floor_m=LEVER_FLOOR_M
                          if self.direction_reads_measured_size_ else 0.0)

    def direction_loglik(self, measured: NDArray[np.float64], predicted: NDArray[np.float64],
                         noise_m: float | NDArray[np.float64]) -> NDArray[np.float64]:
        """`direction_log_density` under this model's κ, outliers and direction rule."""
        return direction_log_density(measured, predicted, noise_m, self.direction_kappa_,
                                     self.outlier_fraction_,
                                     self.direction_reads_measured_size_)

    def fit(self, data: dict[str, NDArray[Any]], config: PegInHoleConfig) -> ContactFilterModel:
        self.direction_reads_measured_size_ = self.reading_direction
        geometry = Geometry.from_config(config)
        state = variant_state(data["variant"])
        pose = data["pose"]
        u = data["tip_offset"] + pose[:, 3:5] - pose[:, 0:2]
        length = geometry.peg_length_m
        levers = LeverTable(geometry.peg_radius_m, geometry.hole_radius_m)
        soft = (data["variant"][:, 7] < SOFT_WRIST_NM_PER_RAD).astype(float)
        self.compliant_contact_ = self.compliant
        # the labels' compliance (F over the stiffness about the contact, rad/m) of a soft
        # wrist (`compliant`; else rigid)
        compliance = (soft * np.maximum(data["wrench"][:, 2], 0.0)
                      / (data["variant"][:, 7] + contact_turn_stiffness_nm_per_rad(config))
                      if self.compliant else None)
        prediction = contact_model(u, state[:, 0:2], state[:, 2:4], geometry, levers,
                                   compliance=compliance)
        ok = (~data["inserted"] & data["converged"] & (data["wrench"][:, 2] >= 1.0)
              & ~prediction.fits)
        if ok.sum() < 20:
            raise ValueError(f"need at least 20 converged contact probes, got {ok.sum()}")
        measured = centre_of_pressure(data["wrench"][ok], length)
        shift = tip_shift(state[ok, 4:6], state[ok, 2:4], length)
        rows = []
        # flat: no relative slope (a turned face's is 0 to rounding)
        flat_limit = 1e-12 if self.compliant else 0.0
        for wrist in (0.0, 1.0):
            flat = (prediction.slope[ok] <= flat_limit) & (soft[ok] == wrist)
            own = measured[flat] - shift[flat] - prediction.balance[ok][flat]
            self.lever_d_m_, lever = _fit_lever(
                np.hypot(*u[ok][flat].T), np.einsum("ij,ij->i", own, _unit(u[ok][flat])),
                geometry, self.knots)
            rows.append(lever)
        self.lever_m_ = np.array(rows)
        prediction = contact_model(u, state[:, 0:2], state[:, 2:4], geometry,
                                   self.levers(geometry), soft, compliance)
        if self.grasp_gain:
            self.grasp_gain_ = fit_grasp_gain(measured - prediction.centroid[ok], shift, u[ok],
                                              prediction.slope[ok] <= flat_limit,
                                              soft[ok] == 1)
        rise = pose[ok, 5] - prediction.height[ok] - length * np.cos(np.hypot(*state[ok, 2:4].T))
        self.height_offset_m_ = float(np.median(rise))
        self.height_std_m_ = float(1.4826 * np.median(np.abs(rise - self.height_offset_m_)))
        self.height_by_wrist_m_ = (_height_by_wrist(rise, soft[ok] == 1) if self.wrist_height
                                   else None)
        sensor = support_sensor_std_m(config, data["wrench"][ok, 2])
        span = 2 * geometry.peg_radius_m
        best = None

        def moved(flat: float) -> NDArray[np.float64]:  # the support's move under the shift
            return self.support_shift(shift, u[ok], prediction.flat_share(flat)[ok], soft[ok])

        for flat in self.flat_slopes:
            error = np.hypot(*(measured - moved(flat) - prediction.support(flat)[ok]).T)
            sigma, outliers, loglik = fit_support_spread(error, sensor, self.outlier_sigmas, span)
            if best is None or loglik > best[0]:
                best = (loglik, flat, sigma, outliers)
        _, self.flat_slope_, self.support_std_m_, self.outlier_fraction_ = best
        self.outlier_fraction_ = float(np.clip(self.outlier_fraction_, 0.01, 0.3))
        predicted = moved(self.flat_slope_) + prediction.support(self.flat_slope_)[ok]
        # A flat contact's load split is the simulator's (statically indeterminate: a grasp
        # offset moves it as the wrist turns, tests/test_variants.py; `grasp_gain` fits the
        # mean share), so its support is read less sharply.
        error = np.hypot(*(measured - predicted).T)
        flat = prediction.slope[ok] <= flat_limit
        self.flat_support_std_m_ = self.support_std_m_
        self.flat_grasp_spread_ = [0.0, 0.0]
        # no flat spread below the edge contacts', with or without the option
        if flat.sum() >= 10 and self.grasp_spread:
            grasp = np.hypot(*state[ok, 4:6].T)
            std, shares = fit_grasp_spread(error[flat], grasp[flat], soft[ok][flat] == 1,
                                           sensor[flat], self.outlier_fraction_, span,
                                           floor_m=self.support_std_m_)
            self.flat_support_std_m_ = std
            self.flat_grasp_spread_ = list(shares)
        elif flat.sum() >= 10:
            self.flat_support_std_m_ = float(max(
                fit_support_spread(error[flat], sensor[flat], self.outlier_sigmas, span)[0],
                self.support_std_m_))
        self.support_std_excludes_sensor_ = True
        noise = np.array([support_noise_m(config, f) for f in data["wrench"][ok, 2]])
        scores = [(float(sum(direction_log_density(mi, pi[None], ni, kappa,
                                                     self.outlier_fraction_,
                                                     self.reading_direction)[0]
                             for mi, pi, ni in zip(measured, predicted, noise, strict=True))),
                   kappa) for kappa in self.kappas]
        self.direction_kappa_ = max(scores)[1]
        self.n_probes_ = int(ok.sum())
        self.geometry_m_ = [geometry.peg_radius_m, geometry.hole_radius_m,
                            geometry.peg_length_m, geometry.capture_radius_m]
        return self

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {k: getattr(self, k) for k in (
            "height_offset_m_", "height_std_m_", "support_std_m_", "flat_support_std_m_",
            "outlier_fraction_", "flat_slope_", "direction_kappa_", "n_probes_")}
        out["support_std_excludes_sensor_"] = bool(self.support_std_excludes_sensor_)
        if self.direction_reads_measured_size_:  # fit 3's rule; absent, a file reads as fit 2
            out["direction_reads_measured_size_"] = True
        out["flat_grasp_spread_"] = [float(v) for v in self.flat_grasp_spread_]
        if self.compliant_contact_:  # absent: a file reads as rigid
            out["compliant_contact_"] = True
        if self.height_by_wrist_m_ is not None:  # absent: one pooled height offset and spread
            out["height_by_wrist_m_"] = [[float(v) for v in row]
                                         for row in self.height_by_wrist_m_]
        if self.grasp_gain_ != UNFITTED_GRASP_GAIN:  # absent: a file reads as unfitted
            out["grasp_gain_"] = [[float(v) for v in row] for row in self.grasp_gain_]
        out["geometry_m_"] = [float(v) for v in self.geometry_m_]
        out["lever_d_m_"] = [float(v) for v in self.lever_d_m_]
        out["lever_m_"] = self.lever_m_.tolist()
        return out

    def save(self, path: str | Path) -> Path:
        return write_text_atomic(Path(path), json.dumps(
            {"kind": "contact-filter", **self.to_dict()}, indent=1))

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> ContactFilterModel:
        model = cls()
        for k in ("height_offset_m_", "height_std_m_", "support_std_m_", "flat_support_std_m_",
                  "outlier_fraction_", "flat_slope_", "direction_kappa_"):
            setattr(model, k, float(values[k]))
        model.n_probes_ = int(values.get("n_probes_", 0))
        model.support_std_excludes_sensor_ = bool(values.get("support_std_excludes_sensor_",
                                                             False))
        model.direction_reads_measured_size_ = bool(values.get(
            "direction_reads_measured_size_", False))
        # the grasp_spread option's key; a model without it is used as fitted (no share)
        model.flat_grasp_spread_ = [float(v) for v in values.get("flat_grasp_spread_",
                                                                 [0.0, 0.0])]
        model.grasp_gain_ = [[float(v) for v in row]
                             for row in values.get("grasp_gain_", UNFITTED_GRASP_GAIN)]
        model.compliant = model.compliant_contact_ = bool(values.get("compliant_contact_",
                                                                     False))
        if "height_by_wrist_m_" in values:
            model.wrist_height = True
            model.height_by_wrist_m_ = [[float(v) for v in row]
                                        for row in values["height_by_wrist_m_"]]
        model.geometry_m_ = [float(v) for v in values["geometry_m_"]]
        model.lever_d_m_ = np.asarray(values["lever_d_m_"], dtype=float)
        model.lever_m_ = np.asarray(values["lever_m_"], dtype=float)
        return model

    @classmethod
    def load(cls, path: str | Path) -> ContactFilterModel:
        return cls.from_dict(json.loads(Path(path).read_text(encoding="utf-8")))


def _by_wrist(soft: float | NDArray[np.float64], stiff: Any, turned: Any) -> NDArray[Any]:
    """Per hypothesis, the stiff wrist's value or, where its flag `soft` is >= 0.5 (the wrist
    turns under the moment), the soft one's."""
    return np.where(np.asarray(soft) >= 0.5, turned, stiff)


def _height_by_wrist(rise: NDArray[np.float64], soft: NDArray[np.bool_]) -> list[list[float]]:
    """The contact height's robust offset and spread (median, 1.4826 MAD; m) per wrist
    (stiff, soft) from the fit's `rise` (flange height over the predicted contact less L cos g)."""
    rows = []
    for name, own in (("stiff", ~soft), ("soft", soft)):
        if own.sum() < 10:
            raise ValueError(f"wrist_height needs at least 10 contact probes on a {name} wrist, "
                             f"got {own.sum()}: fit on the recipe (it draws both wrists)")
        offset = float(np.median(rise[own]))
        rows.append([offset, float(1.4826 * np.median(np.abs(rise[own] - offset)))])
    return rows


def fit_grasp_gain(residual: NDArray[np.float64], shift: NDArray[np.float64],
                   u: NDArray[np.float64], flat: NDArray[np.bool_], soft: NDArray[np.bool_],
                   min_probes: int = 10) -> list[list[float]]:
    """Least-squares gains of the tip's shift off the sensor axis on flat contacts, per
    wrist (stiff, soft), along and across u: `residual` is the measured support less the
    contact's own (m, N x 2), `shift` the tip's (m). A wrist with fewer than `min_probes`
    flat probes whose shift exceeds 0.5 mm keeps gains of 1 (the whole shift)."""
    along, across = _along_across(shift, u)
    gains = []
    for wrist in (False, True):
        pick = flat & (soft == wrist) & (np.hypot(*shift.T) > 5e-4)
        if pick.sum() < min_probes:
            gains.append(list(UNFITTED_GRASP_GAIN[int(wrist)]))
            continue
        row = []
        for part in (along[pick], across[pick]):
            norm = float((part * part).sum())
            row.append(float((residual[pick] * part).sum() / norm) if norm > 0 else 1.0)
        gains.append(row)
    return gains


def fit_support_spread(error: NDArray[np.float64], sensor: NDArray[np.float64],
                outlier_sigmas: float, span: float) -> tuple[float, float, float]:
    """The model's own support spread σ (m): the robust total spread (the Rayleigh median of
    the residuals' sizes) less the training sensor's share in quadrature (its median over
    the probes; at least a tenth of the total is kept). The outlier fraction is the share of
    residuals past `outlier_sigmas` hypot(σ, sensor_i). Returns (σ, outlier fraction, the
    log-likelihood with those per-probe spreads)."""
    total = float(np.median(error) / np.sqrt(2 * np.log(2)))
    sigma = float(np.sqrt(max(total ** 2 - float(np.median(sensor ** 2)), (0.1 * total) ** 2)))
    spread = np.hypot(sigma, sensor)
    outliers = float(np.mean(error > outlier_sigmas * spread))
    loglik = float(np.sum(robust_log_density(error, spread, outliers, 2, span)))
    return sigma, outliers, loglik


def fit_grasp_spread(error: NDArray[np.float64], grasp_m: NDArray[np.float64],
                     soft: NDArray[np.bool_], sensor: NDArray[np.float64], outliers: float,
                     span: float, floor_m: float = 2e-5,
                     shares: NDArray[np.float64] | None = None
                     ) -> tuple[float, tuple[float, float]]:
    """The flat contacts' own support spread σ0 (m) and, per wrist (stiff, soft), the share c
    by which it grows with the grasp offset g: σ = hypot(σ0, c g), with the sensor's share
    added per probe. Maximum likelihood of the residual sizes (the filter's robust 2-D
    density) on a grid, σ0 from `floor_m` to 2 mm and c from `shares` (default 0 to 1.5), with
    BIC's penalty: a wrist's share stays 0 unless it raises the log-likelihood by more than
    ½ ln n of that wrist's probes. Why: on the recipe the soft wrist's share gains 91 nats
    (146 probes), the stiff one's 1.0 (90 probes), which is noise."""
    shares = np.linspace(0.0, 1.5, 31) if shares is None else shares
    best: tuple[float, float, tuple[float, float]] | None = None
    for sigma0 in np.geomspace(floor_m, 2e-3, 41):
        total, picked = 0.0, []
        for wrist in (False, True):
            rows = soft == wrist
            if not rows.any():
                picked.append(0.0)
                continue
            penalty = 0.5 * np.log(rows.sum())
            scores = [float(np.sum(robust_log_density(
                error[rows], np.hypot(np.hypot(sigma0, c * grasp_m[rows]), sensor[rows]),
                outliers, 2, span))) - (penalty if c > 0 else 0.0) for c in shares]
            k = int(np.argmax(scores))
            total += scores[k]
            picked.append(float(shares[k]))
        if best is None or total > best[0]:
            best = (total, float(sigma0), (picked[0], picked[1]))
    assert best is not None
    return best[1], best[2]


def _along_across(shift: NDArray[np.float64], u: NDArray[np.float64]
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """`shift` (N, 2) split into its components along and across each row of `u`."""
    unit = _unit(u)
    along = np.einsum("ij,ij->i", shift, unit)[:, None] * unit
    return along, shift - along


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    size = np.hypot(v[:, 0], v[:, 1])[:, None]
    return v / np.maximum(size, 1e-15)


def _fit_lever(d: NDArray[np.float64], lever: NDArray[np.float64], geometry: Geometry,
               knots: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A piecewise-linear lever |p|(d) through the flat-contact probes (support point along
    the offset), least squares with a small smoothing penalty; where no probe constrains a
    knot it stays near the uniform-pressure lever. Why fitted: the simulator spreads a flat
    contact's load over its contact points, not as a uniform pressure (measured at d = 9 mm:
    a lever of 2.1 mm, against 4.2 mm for uniform pressure)."""
    lo = geometry.hole_radius_m - geometry.peg_radius_m
    grid = np.linspace(lo, geometry.peg_radius_m + geometry.hole_radius_m, knots)
    prior = np.nan_to_num(support_lever_m(grid, geometry.peg_radius_m, geometry.hole_radius_m,
                                          samples=2001), nan=geometry.peg_radius_m)
    basis = np.stack([np.interp(d, grid, np.eye(knots)[k]) for k in range(knots)], axis=1)
    smooth = np.diff(np.eye(knots), 2, axis=0) * 3.0
    anchor = np.eye(knots) * 0.05
    a = np.vstack([basis, smooth, anchor])
    b = np.concatenate([lever, np.zeros(knots - 2), 0.05 * prior])
    values = np.linalg.lstsq(a, b, rcond=None)[0]
    return grid, np.clip(values, 0.0, geometry.peg_radius_m)


def robust_log_density(error: NDArray[np.float64], sigma: float | NDArray[np.float64],
                        outliers: float, dim: int,
                        span: float) -> NDArray[np.float64]:
    """Log density of a residual's size under a Gaussian of std `sigma` per axis (in `dim`
    dimensions, 1 or 2) mixed with a uniform outlier law over `span` (per axis)."""
    gauss = np.exp(-0.5 * (error / sigma) ** 2) / (np.sqrt(2 * np.pi) * sigma) ** dim
    return np.log((1 - outliers) * gauss + outliers / span ** dim)
