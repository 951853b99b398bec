"""A contact filter: the hole's place from a sequence of probes, read with the robot's pose.

Why: under a tilt (of the hole, or of the peg in the gripper) the flat face touches at one edge
point, so one quasi-static wrench reports the tilt, not the offset (results/VARIANTS.md, "where
the peg rests"). What the probes still carry, once combined: the contact height (the GAC holds
Fz, so the measured flange z of a converged probe is the surface height under the contact point
plus a constant), the support point (centre of pressure) moving onto the hole's edge when the
lowest edge point of the face comes over the hole, and every probe that did not insert.

The filter keeps particles over the episode's unknowns, each a vector (SI units):

| index | unknown | unit |
|---|---|---|
| 0-1 | o: the reset's commanded pose minus the taught pose, x y | m |
| 2-3 | a: hole tilt vector (the bore's axis leans by |a| toward a's direction) | rad |
| 4-5 | g: grasp tilt vector (the peg's axis, tip to sensor, leans toward g) | rad |
| 6-7 | grasp offset: the peg's top centre off the sensor axis, x y | m |
| 8 | soft wrist: 1 if the wrist's rotation is soft (< 1000 N·m/rad), else 0 | 1 |
| 9 | re-grasped: 1 if the grasp changed since the pose was taught, else 0 | 1 |

The tip's place over the hole at the reset's pose is u0 = o + (re-grasped) · tip shift: a
grasp present when the pose was taught moved the taught pose with it (the env's taught
pose), a re-grasp did not.

(the tip sits off the sensor axis by the grasp offset less L·sin g, which moves the measured
support point), and weighs them with a geometric contact model (`contact_model`): the face
is a disc of the CAD radius R, the plate a plane with a hole of the CAD radius R_h, both
tilted (small angles);
the peg, rotation held, descends until the lowest face point outside the hole (or the hole's
edge under the face) touches. A few constants the geometry cannot give (the height offset of
the flange over the contact, the noise of each reading, how a near-flat contact spreads its
pressure) are fitted by `ContactFilterModel.fit` from training probes whose labels give the
true state. Nothing privileged is read at test time: the policy sees the wrench and the
robot's own pose (`episode.observe_pose`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from learners.models.wrench_features import centre_of_pressure
from learners.policies.analytic import support_lever_m
from peg_env.atomic_io import write_text_atomic
from peg_env.config import PegInHoleConfig, at_cad_geometry, build_config

STATE_DIM = 10
# The random-walk step of the filter's local moves, per unknown (m, rad, rad, m, -, -).
_LOCAL_STEP = np.array([3e-4, 3e-4, 3e-3, 3e-3, 3e-3, 3e-3, 3e-4, 3e-4, 0.0, 0.0])
# A candidate probe is dropped when its move would take the commanded wrist past the divergence
# limit for more than this share of the particles, or of the prior's offsets (a defence against
# a confident but wrong posterior: the first probes on a tilted part are ambiguous).
RISK_POSTERIOR, RISK_PRIOR = 0.02, 0.25
# The divergence guard's plausible set: of a fixed uniform draw of offsets (each with the
# nuisances of a particle), those whose history log-likelihood is within PLAUSIBLE_NATS of the
# best hypothesis found; and the share of it a candidate may take past the limit.
PLAUSIBLE_DRAWS, PLAUSIBLE_NATS, RISK_PLAUSIBLE = 4000, 8.0, 0.1
RING_STEPS_M = (0.003, 0.006)  # the lengths of the candidate steps around the tip (m)
# Half and ring steps only while the posterior of the hole's place is wider than this (m rms;
# Why: with a narrow one the move to the hole inserts, and a step that promises a split of the
# nuisances only spends probes); never within REPEAT_GAP_M of an earlier probe.
WIDE_POSTERIOR_M, REPEAT_GAP_M = 0.002, 0.0005
ESS_FRACTION = 0.3  # tempering steps and resampling keep this share of effective particles
SOFT_WRIST_NM_PER_RAD = 1000.0  # below this a wrist counts as soft (rotates under the moment)
POSE_SIZE = 6  # observe_pose: commanded x y z, measured x y z (m)


# -- training data: short episodes of probes, with the robot's pose and privileged labels ------

def recipe_config(config: PegInHoleConfig | None = None) -> PegInHoleConfig:
    """The training recipe's configuration for a cell: the randomized preset (every
    per-episode draw, the real sensor and robot) at `config`'s CAD geometry (radii,
    clearance, chamfer, length), with no fixed tilt or grasp error of its own."""
    return at_cad_geometry(build_config("randomized"), config or PegInHoleConfig())


def fit_filter(config: PegInHoleConfig | None = None, n_probes: int = 1200, seed: int = 0
               ) -> tuple[ContactFilterModel, dict[str, NDArray[np.float64]]]:
    """The whole recipe: collect `n_probes` probes under `recipe_config(config)` and fit."""
    recipe = recipe_config(config)
    data = collect_sequences(recipe, n_probes, seed)
    return ContactFilterModel().fit(data, recipe), data


NUISANCE_KEYS = ("hole_tilt_max_rad", "grasp_tilt_max_rad", "grasp_offset_max_m",
                 "rotational_stiffness_range_nm_per_rad")


def collect_sequences(config: PegInHoleConfig | str, n_probes: int = 1200, seed: int = 0,
                      probes_per_episode: int = 6, near_fraction: float = 0.5,
                      near_std_m: float = 0.002, present: float = 0.5
                      ) -> dict[str, NDArray[np.float64]]:
    """Run `n_probes` converged probes in short episodes of `config` (the randomized preset),
    with the pose observed, and return per probe the wrench (N, N·m), the pose (m), the reset's
    commanded pose, the labels (tip offset over the hole, m) and the drawn variant.

    Why episodes: the probes of one episode share a grasp and a tilt, as at test time. Each nuisance
    (hole tilt, grasp tilt, grasp offset, soft wrist rotation) is drawn from the preset's range with
    probability `present` per episode, else left at zero. Why: a flat face on a flat plate (a
    calibrated cell) is a corner of the preset's draws that uniform draws never reach (at a relative
    tilt of 0.1° the support is already the face's edge point), and the spread of its support, which
    the filter needs, is the simulator's contact, not geometry (and it differs between a stiff wrist
    and one that turns under the moment). Probe positions: half uniform over the error range, half
    near the hole (N(0, `near_std_m`) around it, read from the privileged tip offset), where the
    support moves."""
    from peg_env.env import PegInHoleEnv

    base = build_config(config) if isinstance(config, str) else config
    base = base.replace(observe_pose=True, mode="hover")
    envs: dict[tuple[bool, ...], PegInHoleEnv] = {}
    rng = np.random.default_rng(seed)
    r = base.episode.offset_range_m
    rows: dict[str, list[Any]] = {k: [] for k in ("wrench", "pose", "reference", "tip_offset",
                                                  "variant", "inserted", "converged",
                                                  "episode")}
    episode = 0
    while len(rows["wrench"]) < n_probes:
        pattern = tuple(bool(on) for on in rng.random(len(NUISANCE_KEYS)) < present)
        if pattern not in envs:
            off: dict[str, Any] = {k: (0.0, 0.0) if k.endswith("range_nm_per_rad") else 0.0
                                   for k, on in zip(NUISANCE_KEYS, pattern, strict=True)
                                   if not on}
            envs[pattern] = PegInHoleEnv(base.replace(**off))
        env = envs[pattern]
        obs, info = env.reset(seed=int(rng.integers(2**31 - 1)))
        reference = obs[-POSE_SIZE:-3].astype(float)
        variant = list(env.variant_params().values())
        for _ in range(probes_per_episode):
            if len(rows["wrench"]) >= n_probes:
                break
            if rng.random() < near_fraction:
                move = rng.normal(0.0, near_std_m, 2) - info["tip_offset"]
            else:
                move = rng.uniform(-r, r, 2) - info["offset"]
            move = np.clip(move, -base.episode.max_action_m, base.episode.max_action_m)
            obs, _, terminated, truncated, info = env.step(move)
            rows["wrench"].append(obs[:6].astype(float))
            rows["pose"].append(obs[-POSE_SIZE:].astype(float))
            rows["reference"].append(reference)
            rows["tip_offset"].append(np.asarray(info["tip_offset"], dtype=float))
            rows["variant"].append(variant)
            rows["inserted"].append(bool(info["inserted"]))
            rows["converged"].append(bool(info["converged"]))
            rows["episode"].append(episode)
            if terminated or truncated:
                break
        episode += 1
    for env in envs.values():
        env.close()
    return {k: np.asarray(v) for k, v in rows.items()}


# -- the geometric contact model -----------------------------------------------------------------

@dataclass(frozen=True)
class Geometry:
    """What the robot knows from CAD (m): peg radius R, hole radius R_h at the top surface
    (the chamfer's outer edge), the peg's length below the sensor, the capture radius (how far
    off the bore's axis the tip may be and still drop in: the clearance plus the chamfer)."""

    peg_radius_m: float
    hole_radius_m: float
    peg_length_m: float
    capture_radius_m: float

    @classmethod
    def from_config(cls, config: PegInHoleConfig) -> Geometry:
        g = config.geometry
        return cls(g.peg_radius_m, g.hole_radius_m + g.chamfer_m, g.peg_length_m,
                   g.radial_clearance_m + g.chamfer_m)


def _slope(tilt: NDArray[np.float64]) -> NDArray[np.float64]:
    """Tilt vector α(cos φ, sin φ) (rad) -> gradient tan α (cos φ, sin φ) of the tilted plane."""
    size = np.hypot(tilt[..., 0], tilt[..., 1])[..., None]
    return np.where(size > 0, np.tan(size) / np.where(size > 0, size, 1.0), 1.0) * tilt


class ContactPrediction:
    """Per particle: the tip's height at contact over the hole's top centre (m), the support
    point relative to the tip, x y (m) for a point contact and for a flat one, the relative
    face slope |s| (1) and whether the peg fits in the hole (no support)."""

    def __init__(self, height: NDArray[np.float64], point: NDArray[np.float64],
                 centroid: NDArray[np.float64], slope: NDArray[np.float64],
                 fits: NDArray[np.bool_]) -> None:
        self.height, self.point, self.centroid = height, point, centroid
        self.slope, self.fits = slope, fits

    def support(self, flat_slope: float) -> NDArray[np.float64]:
        """Support point: the point contact, blended toward the flat-contact centroid as the
        relative slope falls below `flat_slope` (why: a near-parallel face is pressed flat
        by the contact's own compliance, and its pressure spreads over the support area)."""
        beta = np.exp(-self.slope / max(flat_slope, 1e-12))[:, None]
        return beta * self.centroid + (1.0 - beta) * self.point


class LeverTable:
    """Flat-contact support lever |p|(d) on a table, so that the filter evaluates it for many
    particles at once: by default uniform pressure over the support (`analytic.support_lever_m`),
    or the values fitted (`ContactFilterModel.fit`) at the knots `d`, one row for a stiff
    wrist and one for a soft one (`soft`)."""

    def __init__(self, peg_radius_m: float, hole_radius_m: float, points: int = 300,
                 d: NDArray[np.float64] | None = None,
                 lever: NDArray[np.float64] | None = None) -> None:
        if d is not None and lever is not None:
            self.d, self.lever = np.asarray(d, dtype=float), np.atleast_2d(lever)
            return
        lo = max(hole_radius_m - peg_radius_m, 1e-6)
        self.d = np.linspace(lo, peg_radius_m + hole_radius_m, points)
        lever = support_lever_m(self.d, peg_radius_m, hole_radius_m, samples=2001)
        self.lever = np.atleast_2d(np.nan_to_num(lever, nan=peg_radius_m))

    def __call__(self, d: NDArray[np.float64], soft: NDArray[np.float64] | None = None
                 ) -> NDArray[np.float64]:
        row = self.lever[0]
        stiff = np.interp(d, self.d, row, left=row[0], right=0.0)
        if soft is None or len(self.lever) == 1:
            return stiff
        row = self.lever[1]
        return np.where(soft > 0.5, np.interp(d, self.d, row, left=row[0], right=0.0), stiff)


def contact_model(u: NDArray[np.float64], hole_tilt: NDArray[np.float64],
                  grasp_tilt: NDArray[np.float64], geometry: Geometry,
                  levers: LeverTable, soft: NDArray[np.float64] | None = None
                  ) -> ContactPrediction:
    """Where a rigid, unrotated peg's face first touches the plate as it descends (small
    angles), for tips at `u` (P, 2) relative to the hole's top centre.

    The gap at a face point r (relative to the tip) is tip_z + A·u − s·r with A the plate's
    gradient, G the face's and s = G − A: the contact is the support point maximising s·r, on
    the face's rim outside the hole, on the hole's edge under the face, or where the two
    circles cross; the tip's height is then max s·r − A·u."""
    big_r, hole_r = geometry.peg_radius_m, geometry.hole_radius_m
    a_grad, g_grad = _slope(hole_tilt), _slope(grasp_tilt)
    s = g_grad - a_grad
    s_norm = np.hypot(s[:, 0], s[:, 1])
    s_hat = np.where(s_norm[:, None] > 0, s / np.maximum(s_norm, 1e-15)[:, None], 0.0)
    s_hat[s_norm == 0, 0] = 1.0  # any direction: the values tie
    d = np.hypot(u[:, 0], u[:, 1])
    u_hat = np.where(d[:, None] > 0, u / np.maximum(d, 1e-15)[:, None], 0.0)
    u_hat[d == 0, 0] = 1.0
    neg_inf = -np.inf
    # 1. the rim's own maximum
    rim = big_r * s_hat
    rim_ok = np.hypot(*(u + rim).T) >= hole_r
    values = [np.where(rim_ok, big_r * s_norm, neg_inf)]
    points = [rim]
    # 2. the hole's edge under the face
    edge = hole_r * s_hat - u
    edge_ok = np.hypot(*edge.T) <= big_r
    values.append(np.where(edge_ok, np.einsum("ij,ij->i", s, edge), neg_inf))
    points.append(edge)
    # 3-4. where the rim crosses the hole's edge (the hole's centre is at -u from the tip)
    cross = (d >= abs(hole_r - big_r)) & (d <= big_r + hole_r) & (d > 0)
    x = (d * d + big_r * big_r - hole_r * hole_r) / (2.0 * np.maximum(d, 1e-15))
    h = np.sqrt(np.maximum(big_r * big_r - x * x, 0.0))
    perp = np.stack([-u_hat[:, 1], u_hat[:, 0]], axis=1)
    for sign in (1.0, -1.0):
        p = -x[:, None] * u_hat + sign * h[:, None] * perp
        values.append(np.where(cross, np.einsum("ij,ij->i", s, p), neg_inf))
        points.append(p)
    values_arr = np.stack(values, axis=1)
    best = np.argmax(values_arr, axis=1)
    vmax = values_arr[np.arange(len(u)), best]
    point = np.stack(points, axis=1)[np.arange(len(u)), best]
    fits = ~np.isfinite(vmax)
    height = np.where(fits, -np.inf, vmax) - np.einsum("ij,ij->i", a_grad, u)
    centroid = levers(d, soft)[:, None] * u_hat
    return ContactPrediction(height, point, centroid, s_norm, fits)


# -- the measurement model's constants, fitted from labelled probes -------------------------------

def tip_shift(grasp_offset: NDArray[np.float64], grasp_tilt: NDArray[np.float64],
              length_m: float) -> NDArray[np.float64]:
    """Peg tip minus the sensor axis, x y (m): the top sits at the grasp offset, and the tip
    L below it along an axis leaning toward the grasp tilt (`scene.grasp_pose`)."""
    size = np.hypot(grasp_tilt[..., 0], grasp_tilt[..., 1])[..., None]
    unit = np.where(size > 0, grasp_tilt / np.where(size > 0, size, 1.0), 0.0)
    return grasp_offset - length_m * np.sin(size) * unit


def variant_state(variant: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hole tilt, grasp tilt and grasp offset vectors (N, 6) from `variant_params` rows."""
    def vec(size: NDArray[np.float64], angle: NDArray[np.float64]) -> NDArray[np.float64]:
        return size[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)

    v = np.atleast_2d(variant)
    return np.concatenate([vec(v[:, 0], v[:, 1]), vec(v[:, 4], v[:, 5]), v[:, 2:4]], axis=1)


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


def _direction_log_density(measured: NDArray[np.float64], predicted: NDArray[np.float64],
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
            loglik = float(np.sum(_robust_log_density(error, sigma, outliers, 2,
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
        scores = [(float(sum(_direction_log_density(mi, pi[None], ni, kappa,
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


def _ess(logw: NDArray[np.float64]) -> float:
    """Effective sample size of log-weights."""
    w = np.exp(logw - logw.max())
    return float(w.sum() ** 2 / (w * w).sum())


def _systematic(logw: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.int64]:
    """Systematic resampling indices (less resampling noise than multinomial draws)."""
    w = np.exp(logw - logw.max())
    edges = np.cumsum(w / w.sum())
    edges[-1] = 1.0
    n = len(w)
    return np.searchsorted(edges, (rng.random() + np.arange(n)) / n)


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


def _robust_log_density(error: NDArray[np.float64], sigma: float | NDArray[np.float64],
                        outliers: float, dim: int,
                        span: float) -> NDArray[np.float64]:
    """Log density of a residual's size under a Gaussian of std `sigma` per axis (in `dim`
    dimensions, 1 or 2) mixed with a uniform outlier law over `span` (per axis)."""
    gauss = np.exp(-0.5 * (error / sigma) ** 2) / (np.sqrt(2 * np.pi) * sigma) ** dim
    return np.log((1 - outliers) * gauss + outliers / span ** dim)


# -- the filter and the policy ---------------------------------------------------------------------

@dataclass(frozen=True)
class Prior:
    """Flat prior bounds of the unknowns: |o| per axis (m, the env's error range), |hole
    tilt|, |grasp tilt| (rad), |grasp offset| (m). The defaults (`for_config`) widen the
    randomized preset's draws by `margin` so that a part slightly outside them (the
    extrapolation rows) is not excluded."""

    offset_m: float
    hole_tilt_rad: float
    grasp_tilt_rad: float
    grasp_offset_m: float

    @classmethod
    def for_config(cls, config: PegInHoleConfig, margin: float = 1.5) -> Prior:
        v = build_config("randomized").variation
        return cls(config.episode.offset_range_m, margin * v.hole_tilt_max_rad,
                   margin * v.grasp_tilt_max_rad, margin * v.grasp_offset_max_m)

    def sample(self, n: int, rng: np.random.Generator, present: float = 0.5
               ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """`n` particles and which of their components are free (P, 8). Each nuisance (hole
        tilt, grasp tilt, grasp offset) is exactly zero with probability 1 - `present`, else
        uniform over its disc. Why the spike: a calibrated cell (the nominal rows) has its
        nuisances exactly zero, a set a continuous prior gives no particles (a flat face on a
        flat plate would be a relative slope below the fitted flat slope, 1e-4 of the disc).
        Sizes are uniform (the env's draws): a density 1/|v| over each disc (`log_density`)."""
        out = np.zeros((n, STATE_DIM))
        free = np.ones((n, STATE_DIM), dtype=bool)
        out[:, 0:2] = rng.uniform(-self.offset_m, self.offset_m, (n, 2))
        for k, bound in ((2, self.hole_tilt_rad), (4, self.grasp_tilt_rad),
                         (6, self.grasp_offset_m)):
            radius = bound * rng.random(n)  # size uniform, as the env draws it
            angle = rng.uniform(0, 2 * np.pi, n)
            on = rng.random(n) < present
            out[:, k] = np.where(on, radius * np.cos(angle), 0.0)
            out[:, k + 1] = np.where(on, radius * np.sin(angle), 0.0)
            free[:, k:k + 2] = on[:, None]
        out[:, 8] = rng.random(n) < present  # the wrist turns under the moment
        out[:, 9] = rng.random(n) < present  # re-grasped since the pose was taught
        free[:, 8:10] = False
        return out, free

    def log_density(self, x: NDArray[np.float64], free: NDArray[np.bool_]
                    ) -> NDArray[np.float64]:
        """Log prior density (up to a constant) of the free nuisance vectors: -log|v| each
        (a size uniform over [0, bound] in a uniform direction), -inf outside the bounds."""
        out = np.where(self.inside(x), 0.0, -np.inf)
        for k in (2, 4, 6):
            size = np.hypot(x[:, k], x[:, k + 1])
            out -= np.where(free[:, k], np.log(np.maximum(size, 1e-12)), 0.0)
        return out

    def inside(self, x: NDArray[np.float64]) -> NDArray[np.bool_]:
        return ((np.abs(x[:, 0]) <= self.offset_m) & (np.abs(x[:, 1]) <= self.offset_m)
                & (np.hypot(x[:, 2], x[:, 3]) <= self.hole_tilt_rad)
                & (np.hypot(x[:, 4], x[:, 5]) <= self.grasp_tilt_rad)
                & (np.hypot(x[:, 6], x[:, 7]) <= self.grasp_offset_m))


class ContactFilter:
    """Particles over the unknowns (module docstring), weighted by the probes' readings.

    `use_pose=False` drops the height term (the wrench alone). `spread` widens the fitted
    spreads of the readings (Why: the fit's robust spreads leave out the model's systematic
    errors, and a filter that trusts a 4 µm height too much settles on a wrong hypothesis).
    Why a resample-move step: the unknowns are fixed over the episode, so plain resampling
    would only copy particles; each resampled particle takes Metropolis moves scored on the
    whole history."""

    def __init__(self, model: ContactFilterModel, config: PegInHoleConfig, prior: Prior,
                 n_particles: int, rng: np.random.Generator, use_pose: bool = True,
                 moves: int = 4, pool: int = 8, spread: float = 1.0, guard: bool = False,
                 half_steps: bool = False, recheck: bool = False) -> None:
        self.model, self.config, self.prior = model, config, prior
        self.guard, self.half_steps = guard, half_steps
        geometry = self.geometry = Geometry.from_config(config)
        self.levers = model.levers(geometry)
        self.rng, self.use_pose, self.moves, self.pool = rng, use_pose, moves, pool
        self.restarts, self.max_restarts = 0, 2 + int(recheck)
        self.recheck, self._restarting = recheck, False
        self.spread = spread
        self._prior_offsets = prior.sample(2000, np.random.default_rng(0))[0][:, 0:2]
        # the guard's offsets: a fixed uniform draw over the prior's square
        self._plausible_o = prior.sample(PLAUSIBLE_DRAWS, np.random.default_rng(1))[0][:, 0:2]
        self.particles, self.free = prior.sample(n_particles, rng)
        self.loglik = np.zeros(n_particles)  # each particle's log-likelihood of the history
        self.logw = np.zeros(n_particles)  # importance weights since the last resample
        self.readings: list[Reading] = []

    def tip_over_hole(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """u0: each particle's tip minus hole, x y (m), at the reset's commanded pose."""
        shift = tip_shift(x[:, 6:8], x[:, 4:6], self.geometry.peg_length_m)
        return x[:, 0:2] + x[:, 9:10] * shift

    def _reading_loglik(self, x: NDArray[np.float64], r: Reading) -> NDArray[np.float64]:
        m, geo = self.model, self.geometry
        u = self.tip_over_hole(x) + r.moved
        p = contact_model(u, x[:, 2:4], x[:, 4:6], geo, self.levers, x[:, 8])
        d = np.hypot(u[:, 0], u[:, 1])
        # A probe that did not insert: the tip was not within the capture radius, unless it
        # jammed (the outlier fraction); one that inserted ends the episode, never read here.
        out = np.where(d < geo.capture_radius_m, np.log(m.outlier_fraction_), 0.0)
        if not np.all(np.isfinite(r.support)):
            return out
        contact = ~p.fits
        span = 2 * geo.peg_radius_m
        length = geo.peg_length_m
        if self.use_pose:
            predicted = (p.height + length * np.cos(np.hypot(x[:, 4], x[:, 5]))
                         + m.height_offset_m_)
            err = np.abs(r.flange_z - np.where(contact, predicted, 0.0))
            out += np.where(contact, _robust_log_density(err, self.spread * m.height_std_m_,
                                                         m.outlier_fraction_, 1, 1e-3),
                            np.log(m.outlier_fraction_ / 1e-3))
        support = tip_shift(x[:, 6:8], x[:, 4:6], length) + p.support(m.flat_slope_)
        err = np.hypot(*(r.support - support).T)
        beta = np.exp(-p.slope / max(m.flat_slope_, 1e-12))
        sigma = self.spread * (beta * m.flat_support_std_m_ + (1 - beta) * m.support_std_m_)
        out += np.where(contact, _robust_log_density(err, sigma, m.outlier_fraction_, 2, span),
                        np.log(m.outlier_fraction_ / span ** 2))
        if m.direction_kappa_ > 0:
            out += np.where(contact, _direction_log_density(
                r.support, support, support_noise_m(self.config, r.force_n),
                m.direction_kappa_, m.outlier_fraction_), 0.0)
        return out

    def history_loglik(self, x: NDArray[np.float64], last_power: float = 1.0
                       ) -> NDArray[np.float64]:
        """Log-likelihood of the readings so far, the newest raised to `last_power`."""
        total = np.zeros(len(x))
        for k, r in enumerate(self.readings):
            power = last_power if k == len(self.readings) - 1 else 1.0
            if power:
                total += power * self._reading_loglik(x, r)
        return total

    def update(self, reading: Reading) -> None:
        """Add a reading by tempering (Why: a precise reading against particles drawn from a
        wide prior would leave one survivor): its likelihood is raised to powers rising to 1,
        each step as large as keeps `ESS_FRACTION` of the particles effective; they are
        resampled (systematically) below it, and moved at every step."""
        self.readings.append(reading)
        n = len(self.particles)
        power = 0.0
        if len(self.readings) == 1 and self.pool > 1:
            # The first reading picks its particles from a larger draw of the prior (Why: its
            # posterior is often several modes, and a mode the first particles miss is lost).
            pool, free = self.prior.sample(self.pool * n, self.rng)
            gain = self._reading_loglik(pool, reading)
            power = self._tempering_step(np.zeros(len(pool)), gain, 1.0,
                                         target=float(n))
            index = _systematic(power * gain, self.rng)[
                self.rng.permutation(len(pool))[:n] % len(pool)]
            self.particles, self.free = pool[index], free[index]
            self.logw = np.zeros(n)
        previous = self.loglik.copy()
        increment = self._reading_loglik(self.particles, reading)
        if power > 0:
            previous, increment = self._move(previous, increment, power)
        while power < 1.0:
            step = self._tempering_step(self.logw, increment, 1.0 - power)
            power += step
            self.logw = self.logw + step * increment
            if _ess(self.logw) < ESS_FRACTION * n:
                index = _systematic(self.logw, self.rng)
                self.particles, self.free = self.particles[index], self.free[index]
                previous, increment = previous[index], increment[index]
                self.logw = np.zeros(n)
            previous, increment = self._move(previous, increment, power)
        self.loglik = previous + increment
        if (self.restarts < self.max_restarts and not (self.recheck and self._restarting)
                and self._misfits(increment)):
            self._restart()

    def _misfits(self, increment: NDArray[np.float64]) -> bool:
        """No particle explains the newest reading, or (`recheck`) the best particle of the
        whole history misfits one of its readings (Why: a settled wrong hypothesis, kept
        because the outlier term tolerates a misfit reading, is the max_probes failure;
        the true state, when found, explains every reading)."""
        misfit = self._misfit_loglik()
        if increment.max() < misfit:
            return True
        if not self.recheck or len(self.readings) < 2:
            return False
        best = self.particles[int(np.argmax(self.loglik))][None]
        return min(float(self._reading_loglik(best, r)[0]) for r in self.readings) < misfit

    def _misfit_loglik(self) -> float:
        """A reading's log-likelihood when its support point misses by 3 σ and its height by
        4 σ: below this at every particle, no hypothesis explains the reading."""
        m = self.model
        span = 2 * self.geometry.peg_radius_m
        value = float(_robust_log_density(np.array([3 * self.spread * m.support_std_m_]),
                                          self.spread * m.support_std_m_,
                                          m.outlier_fraction_, 2, span)[0])
        if self.use_pose:
            value += float(_robust_log_density(np.array([4 * self.spread * m.height_std_m_]),
                                               self.spread * m.height_std_m_,
                                               m.outlier_fraction_, 1,
                                               1e-3)[0])
        return value

    def _restart(self) -> None:
        """Start again from a fresh draw of the prior and re-read the whole history (Why:
        the particles have settled in a hypothesis that the newest reading contradicts,
        and the true one has died out; this is rare and costs a pass over the history)."""
        readings = self.readings
        saved = (self.particles, self.free, self.loglik, self.logw)
        self.restarts += 1
        n = len(self.particles)
        self.particles, self.free = self.prior.sample(n, self.rng)
        self.loglik, self.logw = np.zeros(n), np.zeros(n)
        self.readings = []
        self._restarting = True
        for reading in readings:
            self.update(reading)
        self._restarting = False
        if self.recheck and self.loglik.max() < saved[2].max():
            # keep the better of the two searches (by the best history likelihood)
            self.particles, self.free, self.loglik, self.logw = saved

    def plausible_offsets(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The divergence guard's plausible offsets o and their weights: a fixed uniform draw
        of o over the prior's square, each paired with the nuisances (tilts, grasp, flags) of
        a particle drawn by weight, kept (weight 1) if its history log-likelihood is within
        `PLAUSIBLE_NATS` of the best hypothesis found (a particle or a draw; the weights are
        all zero if no draw is). Why not the particles
        alone: after ambiguous probes (over a tilted plate the offset along the plate's level
        line is not seen until the face reaches the hole) they can sit in one part of a
        split posterior, and a move that is safe for them takes the true offset past the
        limit (a corner start, |o| 11-13 mm, needs only a 2-4 mm wrong move). The nuisances
        are usually pinned down early (the heights give the tilt); the offset is not."""
        n = len(self._plausible_o)
        pick = _systematic(self.logw, self.rng)
        pick = pick[np.arange(n) % len(pick)]
        x = self.particles[pick].copy()
        x[:, 0:2] = self._plausible_o
        loglik = self.history_loglik(x)
        best = max(float(loglik.max()), float(self.loglik.max()))
        keep = (loglik >= best - PLAUSIBLE_NATS).astype(float)
        return self._plausible_o, keep / max(keep.sum(), 1.0)

    def hole_spread(self) -> float:
        """The posterior's rms spread of the hole's place (m)."""
        w, u0 = self.weights(), self.tip_over_hole(self.particles)
        return float(np.sqrt(w @ ((u0 - w @ u0) ** 2).sum(axis=1)))

    def weights(self) -> NDArray[np.float64]:
        w = np.exp(self.logw - self.logw.max())
        return w / w.sum()

    @staticmethod
    def _tempering_step(logw: NDArray[np.float64], increment: NDArray[np.float64],
                        most: float, target: float | None = None) -> float:
        """The largest power step (<= `most`) that keeps an ESS of `ESS_FRACTION` of the
        particles (or `target`)."""
        target = ESS_FRACTION * len(increment) if target is None else target
        if _ess(logw + most * increment) >= target:
            return most
        lo, hi = 0.0, most
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if _ess(logw + mid * increment) >= target else (lo, mid)
        return max(lo, 1e-4)

    def _move(self, previous: NDArray[np.float64], increment: NDArray[np.float64],
              power: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Differential-evolution Metropolis moves (Why: the posterior is often several
        separate modes, which a jump along the difference of two particles crosses and a
        fixed Gaussian step does not): x' = x + γ (x_a − x_b), alternating with local
        random-walk steps, on the free components only, each accepted on the tempered
        history. Returns the moved particles' earlier and newest log-likelihoods."""
        x, free = self.particles, self.free
        n = len(x)
        last = self.readings[-1]
        for k in range(self.moves):
            if k % 2 == 0:  # a jump along the difference of two particles
                gamma = (1.0, 0.5)[(k // 2) % 2]
                a, b = self.rng.integers(0, n, n), self.rng.integers(0, n, n)
                step = gamma * (x[a] - x[b])
            else:  # a local random-walk step, coarse to fine
                scale = (1.0, 0.3, 0.1)[(k // 2) % 3]
                step = self.rng.normal(0.0, 1.0, x.shape) * scale * _LOCAL_STEP
            proposal = x + step * free
            prior_new = self.prior.log_density(proposal, free)
            inside = np.isfinite(prior_new)
            new_prev = np.full(n, -np.inf)
            new_inc = np.zeros(n)
            new_prev[inside] = self.history_loglik(proposal[inside], 0.0)
            new_inc[inside] = self._reading_loglik(proposal[inside], last)
            accept = (np.log(self.rng.random(n)) < new_prev + power * new_inc + prior_new
                      - previous - power * increment - self.prior.log_density(x, free))
            x = np.where(accept[:, None], proposal, x)
            previous = np.where(accept, new_prev, previous)
            increment = np.where(accept, new_inc, increment)
            if k % 2 == 1:  # and a switch of one nuisance on or off
                x, free, previous, increment = self._switch(x, free, previous, increment,
                                                            power)
        self.particles, self.free = x, free
        return previous, increment

    def _switch(self, x: NDArray[np.float64], free: NDArray[np.bool_],
                previous: NDArray[np.float64], increment: NDArray[np.float64], power: float
                ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64],
                           NDArray[np.float64]]:
        """Turn one nuisance of each particle on (a fresh draw from its prior) or off (zero),
        or flip a flag; accepted on the likelihood ratio alone (the prior proposes the new
        value, and on and off are equally likely a priori). Why: without it a hypothesis
        (say, "the grasp is offset") that the first resamplings lose never comes back, and
        the filter can settle in a wrong one that its outlier term tolerates."""
        n = len(x)
        group = self.rng.integers(0, 5, n)
        fresh, fresh_free = self.prior.sample(n, self.rng, present=1.0)
        proposal, proposal_free = x.copy(), free.copy()
        for g, k in enumerate((2, 4, 6)):
            pick = group == g
            on = pick & ~free[:, k]
            off = pick & free[:, k]
            proposal[on, k:k + 2] = fresh[on, k:k + 2]
            proposal_free[on, k:k + 2] = True
            proposal[off, k:k + 2] = 0.0
            proposal_free[off, k:k + 2] = False
        for g, k in ((3, 8), (4, 9)):
            pick = group == g
            proposal[pick, k] = 1.0 - x[pick, k]
        del fresh_free
        new_prev = self.history_loglik(proposal, 0.0)
        new_inc = self._reading_loglik(proposal, self.readings[-1])
        accept = (np.log(self.rng.random(n)) < new_prev + power * new_inc
                  - previous - power * increment)
        return (np.where(accept[:, None], proposal, x),
                np.where(accept[:, None], proposal_free, free),
                np.where(accept, new_prev, previous), np.where(accept, new_inc, increment))

    def predict(self, x: NDArray[np.float64], moved: NDArray[np.float64]
                ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Each particle's reading of a probe with the tip moved by `moved` (m) from the
        reset's commanded pose: flange height (m), support point (m) and inserted."""
        m, geo = self.model, self.geometry
        u = self.tip_over_hole(x) + moved
        p = contact_model(u, x[:, 2:4], x[:, 4:6], geo, self.levers, x[:, 8])
        height = np.where(p.fits, 0.0, p.height) + geo.peg_length_m * np.cos(
            np.hypot(x[:, 4], x[:, 5])) + m.height_offset_m_
        support = tip_shift(x[:, 6:8], x[:, 4:6], geo.peg_length_m) + p.support(m.flat_slope_)
        return height, support, np.hypot(u[:, 0], u[:, 1]) < geo.capture_radius_m

    def best_target(self, candidates: int, active: bool, safe_radius_m: float
                    ) -> NDArray[np.float64]:
        """Where to put the tip next, as the move t from the reset's commanded pose (m).

        Passive: the posterior mean of the hole. Active: of candidate probes (the holes of
        some particles, the mean), the one that leaves the least expected spread of the
        hole's place: for each particle of a subsample taken as the truth, the reading it
        predicts weighs the others by how alike their predictions are (an insertion ends the
        search: spread 0). Why: after one probe on a tilted part the posterior is wide and
        often split, and the probe most likely to insert is a gamble where one that splits
        the hypotheses is not. Candidates: the mean, the holes of `candidates` particles,
        and (`half_steps`) half steps toward each and known steps around the tip. The
        divergence guard drops those whose move would take the commanded wrist beyond
        `safe_radius_m` of the taught pose for more than `RISK_POSTERIOR` of the particles,
        or more than `RISK_PLAUSIBLE` of the plausible set (`guard`, `plausible_offsets`;
        without it `RISK_PRIOR` of the prior's offsets); if none is left, the least risky.
        The chosen target's two risks are kept in `last_risks`."""
        x, w = self.particles, self.weights()
        u0 = self.tip_over_hole(x)
        mean = -(w @ u0)
        if not active:
            return mean
        rng = self.rng
        pick = _systematic(np.log(w + 1e-300), rng)[rng.choice(len(x), size=min(192, len(x)),
                                                                replace=False)]
        sub, sub_u0 = x[pick], u0[pick]
        holes = np.vstack([mean, -u0[rng.choice(len(x), size=candidates, p=w)]])
        if self.half_steps and self.hole_spread() > WIDE_POSTERIOR_M:
            # Half steps from where the tip is, toward each candidate (Why: from a corner,
            # or between two modes, the full move to either mode's hole is too risky, and
            # probing the mean again reads nothing new).
            # And steps of known length in 8 directions (Why: over a tilted plate the
            # hypotheses that every probe so far leaves standing lie along the plate's
            # level line, where the particles' holes all are; a step across it, bringing
            # the face's lowest point over one hypothesis' hole, splits them).
            here = self.readings[-1].moved
            angles = np.arange(8) * np.pi / 4
            ring = np.concatenate([r * np.column_stack([np.cos(angles), np.sin(angles)])
                                   for r in RING_STEPS_M])
            extra = np.vstack([here + 0.5 * (holes - here), here + ring])
            # not where a probe already read (the model may promise a split that the
            # contact does not give, and a repeated probe reads the same)
            probed = np.array([r.moved for r in self.readings])
            gap = np.hypot(*(extra[:, None, :] - probed[None]).transpose(2, 0, 1)).min(axis=1)
            holes = np.vstack([holes, extra[gap > REPEAT_GAP_M]])
        plausible_o, plausible_w = self.plausible_offsets() if self.guard else (None, None)
        scale_h = 3.0 * self.model.height_std_m_
        scale_c = 2.0 * self.model.support_std_m_
        best, best_score, best_risks = None, np.inf, (0.0, 0.0)
        safest, lowest, safest_risks = mean, np.inf, (0.0, 0.0)
        prior_o = self._prior_offsets
        for t in holes:
            risk_post = float(np.mean(np.hypot(*(sub[:, 0:2] + t).T) > safe_radius_m))
            if plausible_o is None:
                risk_prior = float(np.mean(np.hypot(*(prior_o + t).T) > safe_radius_m))
            else:
                risk_prior = float(plausible_w @ (np.hypot(*(plausible_o + t).T)
                                                  > safe_radius_m))
            if risk_post + risk_prior < lowest:
                safest, lowest, safest_risks = t, risk_post + risk_prior, (risk_post,
                                                                          risk_prior)
            if risk_post > RISK_POSTERIOR or risk_prior > (RISK_PLAUSIBLE if self.guard
                                                            else RISK_PRIOR):
                continue
            height, support, inserted = self.predict(sub, t)
            y = np.column_stack([height / scale_h, support / scale_c])
            if not self.use_pose:
                y = y[:, 1:]
            norms = (y * y).sum(axis=1)
            dist = norms[:, None] + norms[None, :] - 2.0 * (y @ y.T)
            kernel = np.exp(-0.5 * np.clip(dist, 0.0, 50.0)) * (inserted[:, None] == inserted)
            w = kernel / kernel.sum(axis=0, keepdims=True)
            centre = w.T @ sub_u0
            spread = w.T @ (sub_u0 ** 2).sum(axis=1) - (centre ** 2).sum(axis=1)
            score = float(np.mean(np.where(inserted, 0.0, spread)))
            if score < best_score:
                best, best_score, best_risks = t, score, (risk_post, risk_prior)
        self.last_risks = safest_risks if best is None else best_risks
        return safest if best is None else best


class ContactFilterPolicy:
    """Probe at the estimate, then after each probe update the contact filter and put the tip
    where the posterior says the hole is (`active`: at the candidate probe expected to leave
    the least spread of the hole's place, `ContactFilter.best_target`).

    Ablation switches (issue 20): `use_pose` (the contact height), `use_history` (False: the
    posterior from the last probe alone, as a one-wrench reader), `active`. Deterministic: the
    particles are drawn from `seed` at every `reset`. Reads `obs[:6]` (the wrench) and
    `obs[-6:]` (the pose, `episode.observe_pose`); nothing from `info`."""

    name = "contact-filter"
    needs_pose = True

    def __init__(self, model: ContactFilterModel, config: PegInHoleConfig,
                 n_particles: int = 4000, seed: int = 0, use_pose: bool = True,
                 use_history: bool = True, active: bool = True, moves: int = 4,
                 candidates: int = 40, prior_margin: float = 1.5, spread: float = 1.0,
                 guard: bool = False, half_steps: bool = False, recheck: bool = False
                 ) -> None:
        self.guard, self.half_steps, self.recheck = guard, half_steps, recheck
        self.model = model
        self.config = config
        self.n_particles = n_particles
        self.seed = seed
        self.use_pose = use_pose
        self.use_history = use_history
        self.active = active
        self.moves = moves
        self.candidates = candidates
        self.prior_margin = prior_margin
        self.spread = spread
        self.geometry = Geometry.from_config(config)
        known = [self.geometry.peg_radius_m, self.geometry.hole_radius_m,
                 self.geometry.peg_length_m, self.geometry.capture_radius_m]
        if not np.allclose(model.geometry_m_, known, rtol=0, atol=1e-9):
            raise ValueError(f"the contact-filter model was fitted for the geometry "
                             f"{model.geometry_m_} (R, R_h, L, capture; m), not {known}: "
                             "fit one at this geometry (pih fit-filter --config ...)")
        self.prior = Prior.for_config(config, prior_margin)
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._reference: NDArray[np.float64] | None = None
        self.filter = self._new_filter()

    def _new_filter(self) -> ContactFilter:
        return ContactFilter(self.model, self.config, self.prior, self.n_particles, self._rng,
                             self.use_pose, self.moves, spread=self.spread,
                             guard=self.guard, half_steps=self.half_steps,
                             recheck=self.recheck)

    def act(self, obs: NDArray[np.float32], info: dict[str, Any]) -> NDArray[np.float64]:
        pose = np.asarray(obs[-POSE_SIZE:], dtype=float)
        if self._reference is None:  # the reset's hover pose: probe at the estimate first
            self._reference = pose[0:2].copy()
            return np.zeros(2)
        reading = read_probe(obs, self._reference, self.geometry.peg_length_m)
        if not self.use_history:
            self.filter = self._new_filter()
        self.filter.update(reading)
        safe = self.config.episode.divergence_limit_m - 5e-4
        target = self.filter.best_target(self.candidates, self.active, safe)
        limit = self.config.episode.divergence_limit_m - 1e-3
        size = np.hypot(*target)
        if size > limit:  # never command past the divergence limit around the estimate
            target *= limit / size
        bound = self.config.episode.max_action_m
        return np.clip(self._reference + target - pose[0:2], -bound, bound)
