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

SOFT_WRIST_NM_PER_RAD = 1000.0  # below this a wrist counts as soft (rotates under the moment)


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


def read_probe(obs: NDArray[np.float32], reference_xy: NDArray[np.float64], lever_m: float,
               min_force_n: float = 1.0) -> Reading:
    """The reading of an observation with the pose appended (`episode.observe_pose`)."""
    wrench = np.asarray(obs[:6], dtype=float)
    pose = np.asarray(obs[-POSE_SIZE:], dtype=float)
    support = (centre_of_pressure(wrench, lever_m)[0] if wrench[2] >= min_force_n
               else np.full(2, np.nan))
    return Reading(pose[3:5] - reference_xy, float(pose[5]), support, False, float(wrench[2]))


def support_noise_m(config: PegInHoleConfig, force_n: float) -> float:
    """How far the sensor alone can move the support point read at `force_n` (m): the
    torque's noise and resolution, and the lateral force's times the lever (the robot knows
    its sensor's figures), over Fz; a floor of 5 µm."""
    s, lever = config.sensor, config.geometry.peg_length_m
    moment = (s.torque_noise_std_nm + s.torque_resolution_nm
              + lever * (s.force_noise_std_n + s.force_resolution_n))
    return max(moment / max(force_n, 1e-3), 5e-6)


def direction_log_density(measured: NDArray[np.float64], predicted: NDArray[np.float64],
                           noise_m: float, kappa: float, outliers: float
                           ) -> NDArray[np.float64]:
    """Log density of the support's direction: von Mises of concentration κ·q about the
    predicted direction, q = how far both points stand out of the sensor's noise (a tiny
    support point still points the right way on a clean sensor: a soft wrist resting 8 mm
    off the hole reads 0.07 mm, toward the offset), mixed with uniform outliers."""
    size_m = np.hypot(*np.atleast_2d(measured).T)
    size_p = np.hypot(predicted[:, 0], predicted[:, 1])
    q = (size_m ** 2 / (size_m ** 2 + noise_m ** 2)) * (size_p ** 2 / (size_p ** 2 + noise_m ** 2))
    cos = (predicted @ np.atleast_2d(measured).T)[:, 0] / np.maximum(size_m * size_p, 1e-15)
    k = kappa * q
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
    a contact counts as flat (`ContactPrediction.support`), chosen by likelihood on a grid."""

    def __init__(self, flat_slopes: tuple[float, ...] = (1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 3e-3),
                 outlier_sigmas: float = 4.0, knots: int = 15,
                 kappas: tuple[float, ...] = (0.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)) -> None:
        self.flat_slopes = flat_slopes
        self.kappas = kappas
        self.outlier_sigmas = outlier_sigmas
        self.knots = knots

    def levers(self, geometry: Geometry) -> LeverTable:
        """The fitted flat-contact lever table."""
        return LeverTable(geometry.peg_radius_m, geometry.hole_radius_m, d=self.lever_d_m_,
                          lever=self.lever_m_)

    def fit(self, data: dict[str, NDArray[Any]], config: PegInHoleConfig) -> ContactFilterModel:
        geometry = Geometry.from_config(config)
        state = variant_state(data["variant"])
        pose = data["pose"]
        u = data["tip_offset"] + pose[:, 3:5] - pose[:, 0:2]
        length = geometry.peg_length_m
        levers = LeverTable(geometry.peg_radius_m, geometry.hole_radius_m)
        prediction = contact_model(u, state[:, 0:2], state[:, 2:4], geometry, levers)
        ok = (~data["inserted"] & data["converged"] & (data["wrench"][:, 2] >= 1.0)
              & ~prediction.fits)
        if ok.sum() < 20:
            raise ValueError(f"need at least 20 converged contact probes, got {ok.sum()}")
        measured = centre_of_pressure(data["wrench"][ok], length)
        shift = tip_shift(state[ok, 4:6], state[ok, 2:4], length)
        soft = (data["variant"][:, 7] < SOFT_WRIST_NM_PER_RAD).astype(float)
        rows = []
        for wrist in (0.0, 1.0):
            flat = (prediction.slope[ok] == 0) & (soft[ok] == wrist)
            self.lever_d_m_, lever = _fit_lever(
                np.hypot(*u[ok][flat].T), np.einsum("ij,ij->i", measured[flat] - shift[flat],
                                                     _unit(u[ok][flat])), geometry, self.knots)
            rows.append(lever)
        self.lever_m_ = np.array(rows)
        prediction = contact_model(u, state[:, 0:2], state[:, 2:4], geometry,
                                   self.levers(geometry), soft)
        rise = pose[ok, 5] - prediction.height[ok] - length * np.cos(np.hypot(*state[ok, 2:4].T))
        self.height_offset_m_ = float(np.median(rise))
        self.height_std_m_ = float(1.4826 * np.median(np.abs(rise - self.height_offset_m_)))
        best = None
        for flat in self.flat_slopes:
            error = np.hypot(*(measured - shift - prediction.support(flat)[ok]).T)
            sigma = float(np.median(error) / np.sqrt(2 * np.log(2)))  # Rayleigh median
            outliers = float(np.mean(error > self.outlier_sigmas * sigma))
            loglik = float(np.sum(robust_log_density(error, sigma, outliers, 2,
                                                      2 * geometry.peg_radius_m)))
            if best is None or loglik > best[0]:
                best = (loglik, flat, sigma, outliers)
        _, self.flat_slope_, self.support_std_m_, self.outlier_fraction_ = best
        self.outlier_fraction_ = float(np.clip(self.outlier_fraction_, 0.01, 0.3))
        predicted = shift + prediction.support(self.flat_slope_)[ok]
        # A flat contact's load split is the simulator's (statically indeterminate: a grasp
        # offset changes it, tests/test_variants.py), so its support is read less sharply.
        error = np.hypot(*(measured - predicted).T)
        flat = prediction.slope[ok] == 0
        self.flat_support_std_m_ = float(max(
            np.median(error[flat]) / np.sqrt(2 * np.log(2)), self.support_std_m_)
            if flat.sum() >= 10 else self.support_std_m_)
        noise = np.array([support_noise_m(config, f) for f in data["wrench"][ok, 2]])
        scores = [(float(sum(direction_log_density(mi, pi[None], ni, kappa,
                                                     self.outlier_fraction_)[0]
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
        model.geometry_m_ = [float(v) for v in values["geometry_m_"]]
        model.lever_d_m_ = np.asarray(values["lever_d_m_"], dtype=float)
        model.lever_m_ = np.asarray(values["lever_m_"], dtype=float)
        return model

    @classmethod
    def load(cls, path: str | Path) -> ContactFilterModel:
        return cls.from_dict(json.loads(Path(path).read_text(encoding="utf-8")))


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
