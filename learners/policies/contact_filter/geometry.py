"""The contact filter's geometric contact model: where a rigid, unrotated peg's face first
touches a tilted plate with a hole, from CAD radii alone (small angles), and where the
grasp puts the tip."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from learners.policies.analytic import support_lever_m
from peg_env.config import PegInHoleConfig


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
                 fits: NDArray[np.bool_], balance: NDArray[np.float64] | None = None,
                 crossing: NDArray[np.bool_] | None = None,
                 chord: NDArray[np.float64] | None = None) -> None:
        self.height, self.point, self.centroid = height, point, centroid
        self.slope, self.fits = slope, fits
        # where the support is one of the rim's two crossings of the hole's edge, and those
        # crossings (P, 2, 2; m): the face then rests on the chord between them
        self.crossing = np.zeros(len(point), dtype=bool) if crossing is None else crossing
        self.chord = np.zeros((len(point), 2, 2)) if chord is None else chord
        # where a turning wrist's moment balances (`compliant_support`; 0 on a rigid one),
        # already in `point` and `centroid`
        self.balance = np.zeros_like(point) if balance is None else balance

    def flat_share(self, flat_slope: float) -> NDArray[np.float64]:
        """How flat each contact counts (0-1): 1 at zero relative slope, falling as the slope
        passes `flat_slope`."""
        return np.exp(-self.slope / max(flat_slope, 1e-12))

    def support(self, flat_slope: float) -> NDArray[np.float64]:
        """Support point: the point contact, blended toward the flat-contact centroid as the
        relative slope falls below `flat_slope` (why: a near-parallel face is pressed flat
        by the contact's own compliance, and its pressure spreads over the support area)."""
        beta = self.flat_share(flat_slope)[:, None]
        return beta * self.centroid + (1.0 - beta) * self.point


class LeverTable:
    """Flat-contact support lever |p|(d) on a table, so that the filter evaluates it for many
    particles at once: by default uniform pressure over the support (`analytic.support_lever_m`),
    or the values fitted (`ContactFilterModel.fit`) at the knots `d`, one row for a stiff
    wrist and one for a soft one (`soft`)."""

    def __init__(self, peg_radius_m: float, hole_radius_m: float, points: int = 300,
                 d: NDArray[np.float64] | None = None,
                 lever: NDArray[np.float64] | None = None, floor_m: float = 0.0) -> None:
        # the least lever while the hole's edge is under the face (d < R + R_h): it keeps the
        # support's direction (along the offset) defined where the fitted size is 0
        self.floor_m = floor_m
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
            return self._floored(d, stiff)
        row = self.lever[1]
        return self._floored(d, np.where(
            soft > 0.5, np.interp(d, self.d, row, left=row[0], right=0.0), stiff))

    def _floored(self, d: NDArray[np.float64], lever: NDArray[np.float64]
                 ) -> NDArray[np.float64]:
        if self.floor_m <= 0:
            return lever
        return np.where(d < self.d[-1], np.maximum(lever, self.floor_m), lever)


def contact_model(u: NDArray[np.float64], hole_tilt: NDArray[np.float64],
                  grasp_tilt: NDArray[np.float64], geometry: Geometry,
                  levers: LeverTable, soft: NDArray[np.float64] | None = None,
                  compliance: NDArray[np.float64] | None = None) -> ContactPrediction:
    """Where a rigid, unrotated peg's face first touches the plate as it descends (small
    angles), for tips at `u` (P, 2) relative to the hole's top centre.

    The gap at a face point r (relative to the tip) is tip_z + A·u − s·r with A the plate's
    gradient, G the face's and s = G − A: the contact is the support point maximising s·r, on
    the face's rim outside the hole, on the hole's edge under the face, or where the two
    circles cross; the tip's height is then max s·r − A·u.

    `compliance` (P,; rad/m): the wrist's rotation per metre of support lever, F/k for a
    contact force F on a rotational stiffness k; where it is above 0 the face turns under
    the contact's moment (`compliant_support`)."""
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
    crossing = (best >= 2) & ~fits
    chord = np.stack(points[2:4], axis=1)
    height = np.where(fits, -np.inf, vmax) - np.einsum("ij,ij->i", a_grad, u)
    centroid = levers(d, soft)[:, None] * u_hat
    if compliance is not None and np.any(compliance > 0):
        turned = (compliance > 0) & ~fits
        c = compliance[turned]
        p, value, slope, on_chord = compliant_support(s[turned], c, u[turned], geometry)
        height[turned] = value - np.einsum("ij,ij->i", a_grad[turned], u[turned])
        balance = np.zeros_like(point)
        point, s_norm = point.copy(), s_norm.copy()
        point[turned], s_norm[turned], balance[turned] = p, slope, p
        # a face the wrist has laid flat presses where its moment balances (p), spread
        # about it by the flat contact's own lever
        crossing = crossing.copy()  # a turned face rests on the chord where p lies on it
        crossing[turned] = on_chord
        return ContactPrediction(height, point, centroid + balance, s_norm, fits, balance,
                                 crossing, chord)
    return ContactPrediction(height, point, centroid, s_norm, fits, crossing=crossing,
                             chord=chord)


def compliant_support(s: NDArray[np.float64], compliance: NDArray[np.float64],
                      u: NDArray[np.float64], geometry: Geometry
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                                 NDArray[np.bool_]]:
    """The support point p (m), the contact value (φ·p, m), the turned face's slope |φ| and
    whether p lies on the chord of a face whose wrist turns under the contact's moment, for
    relative slopes `s` (P, 2), compliances c (P,; rad/m, `contact_model`) and tips at `u`
    over the hole.

    Why a projection: the wrist turns the face by θ = c p (the moment F p over the stiffness
    k), so its slope becomes φ = s − θ, and it rests where the spring's energy ½ k |θ|² plus
    the contact force's work F max_r φ·r over the face's support region K (the face's disc
    outside the hole) is least. That minimum is the proximal point of K's support function:
    p is the projection of s / c onto K's convex hull, the disc cut by the chord through the
    two crossing points of the rim and the hole's edge. Rigid (c → 0) it is the point
    maximising s·r; flat (s = 0) the point of K nearest the axis. Measured against the env
    (results/CONTACT_FILTER.md, the compliant contact): within 0.1-1.7 mm at 5-25 N·m/rad,
    where the rigid model misses by 4-5 mm."""
    big_r, hole_r = geometry.peg_radius_m, geometry.hole_radius_m
    q = s / compliance[:, None]
    d = np.hypot(u[:, 0], u[:, 1])
    u_hat = u / np.maximum(d, 1e-15)[:, None]
    cross = (d > abs(hole_r - big_r)) & (d < big_r + hole_r)
    x = np.where(cross, (d * d + big_r * big_r - hole_r * hole_r)
                 / (2.0 * np.maximum(d, 1e-15)), big_r)  # the chord at r·û = −x
    half = np.sqrt(np.maximum(big_r * big_r - x * x, 0.0))
    size = np.hypot(q[:, 0], q[:, 1])
    on_disc = q * np.minimum(1.0, big_r / np.maximum(size, 1e-15))[:, None]
    perp = np.stack([-u_hat[:, 1], u_hat[:, 0]], axis=1)
    along = np.clip(np.einsum("ij,ij->i", q, perp), -half, half)
    on_chord = -x[:, None] * u_hat + along[:, None] * perp
    disc_ok = np.einsum("ij,ij->i", on_disc, u_hat) >= -x - 1e-12
    gap_disc = np.where(disc_ok, np.hypot(*(q - on_disc).T), np.inf)
    gap_chord = np.where(cross, np.hypot(*(q - on_chord).T), np.inf)
    chord = gap_chord < gap_disc
    p = np.where(chord[:, None], on_chord, on_disc)
    phi = s - compliance[:, None] * p
    return p, np.einsum("ij,ij->i", phi, p), np.hypot(phi[:, 0], phi[:, 1]), chord


def tip_shift(grasp_offset: NDArray[np.float64], grasp_tilt: NDArray[np.float64],
              length_m: float) -> NDArray[np.float64]:
    """Peg tip minus the sensor axis, x y (m): the top sits at the grasp offset, and the tip
    L below it along an axis leaning toward the grasp tilt (`scene.grasp_pose`)."""
    size = np.hypot(grasp_tilt[..., 0], grasp_tilt[..., 1])[..., None]
    unit = np.where(size > 0, grasp_tilt / np.where(size > 0, size, 1.0), 0.0)
    return grasp_offset - length_m * np.sin(size) * unit


def rock_tilt(tilt_rad: NDArray[np.float64]) -> NDArray[np.float64]:
    """The tilt a rocking probe (`episode.tilt_action`: hinge_x = rx, then hinge_y = ry; rad)
    gives the peg, in the grasp tilt's convention (the axis, tip to sensor, leans toward it):
    (ry, -rx), to first order."""
    tilt = np.asarray(tilt_rad, dtype=float)
    return np.stack([tilt[..., 1], -tilt[..., 0]], axis=-1)


def rocked_flange_height(tip_xy: NDArray[np.float64], grasp_tilt: NDArray[np.float64],
                         tilt_rad: NDArray[np.float64], length_m: float) -> NDArray[np.float64]:
    """The flange's height over the peg tip (m) with the wrist turned by `tilt_rad` (rx, ry):
    -(R_x(rx) R_y(ry) v)_z for the tip's place in the flange frame v = (t, -L cos|g|), t =
    `tip_shift`: L cos|g| cos rx cos ry + t_x sin ry cos rx - t_y sin rx. Why the t terms: the
    robot turns the flange about the nominal tip, and a tip off the sensor axis (a grasp
    offset) rises or falls by t times the angle (results/CONTACT_FILTER.md, far starts)."""
    rx, ry = float(tilt_rad[0]), float(tilt_rad[1])
    level = length_m * np.cos(np.hypot(grasp_tilt[:, 0], grasp_tilt[:, 1]))
    return (level * np.cos(rx) * np.cos(ry) + tip_xy[:, 0] * np.sin(ry) * np.cos(rx)
            - tip_xy[:, 1] * np.sin(rx))


def variant_state(variant: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hole tilt, grasp tilt and grasp offset vectors (N, 6) from `variant_params` rows."""
    def vec(size: NDArray[np.float64], angle: NDArray[np.float64]) -> NDArray[np.float64]:
        return size[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)

    v = np.atleast_2d(variant)
    return np.concatenate([vec(v[:, 0], v[:, 1]), vec(v[:, 4], v[:, 5]), v[:, 2:4]], axis=1)
