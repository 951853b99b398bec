"""The contact filter's belief: particles over the episode's unknowns (the package
docstring's table), weighted by the probes' readings with tempering and resample-move
steps, and the choice of the next probe."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from learners.policies.contact_filter.calibration import GraspCalibration
from learners.policies.contact_filter.geometry import (
    ContactPrediction,
    Geometry,
    contact_model,
    rock_tilt,
    rocked_flange_height,
    tip_shift,
)
from learners.policies.contact_filter.measurement import (
    ContactFilterModel,
    Reading,
    contact_turn_stiffness_nm_per_rad,
    robust_log_density,
    support_noise_m,
)
from peg_env.config import PegInHoleConfig, build_config
from peg_env.probe import gac_steady_force_n

STATE_DIM = 10
# The random-walk step of the filter's local moves, per unknown (m, rad, rad, m, -, -).
_LOCAL_STEP = np.array([3e-4, 3e-4, 3e-3, 3e-3, 3e-3, 3e-3, 3e-4, 3e-4, 0.0, 0.0])
# With a compliant contact model (`ContactFilterModel(compliant=True)`) the particles carry
# an eleventh unknown: a soft wrist's compliance about the contact (rad/(N·m); 0 when stiff),
# and its local step.
COMPLIANCE, COMPLIANCE_STEP = 10, 0.003
# A candidate probe is dropped when its move would take the commanded wrist past the divergence
# limit for more than this share of the particles, or of the prior's offsets (a defence against
# a confident but wrong posterior: the first probes on a tilted part are ambiguous).
RISK_POSTERIOR, RISK_PRIOR = 0.02, 0.25
# The divergence guard's plausible set: of a fixed uniform draw of offsets (each with the
# nuisances of a particle), those whose history log-likelihood is within PLAUSIBLE_NATS of the
# best hypothesis found; and the share of it a candidate may take past the limit.
PLAUSIBLE_DRAWS, PLAUSIBLE_NATS, RISK_PLAUSIBLE = 4000, 8.0, 0.1
# The shrinking check (`shrink`): the chosen move, measured on every particle (weighted) and the
# whole plausible set, is pulled back toward where the tip is by these shares of its length
# until it passes the limits; failing all, the last share is taken.
SHRINK_SHARES = (1.0, 0.75, 0.5, 0.35, 0.25)
# The loosening guard (`risk_plausible_final`): the share of the plausible set a move may take
# past the limit stays at `risk_plausible` while at most RAMP_HOLD_READINGS probes have been
# read, then rises linearly to `risk_plausible_final` for the episode's last probe.
RAMP_HOLD_READINGS = 3
# The chord contact's share (`chord_share`): the prior weight of a crossing contact's support
# lying anywhere on its chord rather than at the crossing point. 0.05: the best of 0.02-0.2 for
# the truth's likelihood on 300 recipe probes of seed 0 (+61 nats on 161 crossing contacts; 0.05
# and 0.1 tie); on 300 fresh ones of seed 11, +39 (results/CONTACT_FILTER.md).
CHORD_SHARE = 0.05
RING_STEPS_M = (0.003, 0.006)  # the lengths of the candidate steps around the tip (m)
# Rocking probes (`rocking`): the wrist turned by ROCK_RAD so that the face's lowest edge point
# lies in one of ROCK_DIRECTIONS directions, the tip where it is (`episode.tilt_action`).
ROCK_RAD, ROCK_DIRECTIONS = float(np.radians(2.0)), 8
# Half and ring steps only while the posterior of the hole's place is wider than this (m rms;
# Why: with a narrow one the move to the hole inserts, and a step that promises a split of the
# nuisances only spends probes); never within REPEAT_GAP_M of an earlier probe.
WIDE_POSTERIOR_M, REPEAT_GAP_M = 0.002, 0.0005
ESS_FRACTION = 0.3  # tempering steps and resampling keep this share of effective particles


def _ess(logw: NDArray[np.float64]) -> float:
    """Effective sample size of log-weights."""
    w = np.exp(logw - logw.max())
    return float(w.sum() ** 2 / (w * w).sum())


def _share_past(offsets: NDArray[np.float64], move: NDArray[np.float64], radius_m: float,
                weights: NDArray[np.float64] | None = None) -> float:
    """The share of `offsets` (N, 2; m; equal weights, or `weights` summing to 1) that `move`
    takes beyond `radius_m` of the taught pose: the divergence guard's risk of a move."""
    past = np.hypot(*(offsets + move).T) > radius_m
    return float(np.mean(past) if weights is None else weights @ past)


def _nearest_on_chord(support: NDArray[np.float64], measured: NDArray[np.float64],
                      p: ContactPrediction, beta: NDArray[np.float64]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The predicted supports with each crossing contact's point slid along its chord (the
    segment between the rim's two crossings of the hole's edge) to where it best explains the
    `measured` support. Why: a face resting across the hole's edge touches on that whole
    segment, and how the load splits along it turns on micro-radians of tilt and on the
    wrist's compliance (results/CONTACT_FILTER.md, episode 25's chord contact), which the
    point contact model cannot resolve. Also returns each chord's length as the support
    spans it (m; 0 off the crossings), for the density's spread along it."""
    on = p.crossing
    length = np.zeros(len(support))
    if not np.any(on):
        return support, length
    scale = (1.0 - beta[on])[:, None]
    rest = support[on] - scale * p.point[on]  # the shift and the flat share's part
    a, b = scale * p.chord[on, 0], scale * p.chord[on, 1]
    ab = b - a
    t = np.einsum("ij,ij->i", measured - rest - a, ab) / np.maximum(
        np.einsum("ij,ij->i", ab, ab), 1e-18)
    out = support.copy()
    out[on] = rest + a + np.clip(t, 0.0, 1.0)[:, None] * ab
    length[on] = np.hypot(ab[:, 0], ab[:, 1])
    return out, length


def _summed(place: NDArray[np.float64], direction: NDArray[np.float64] | None
            ) -> NDArray[np.float64]:
    """A support reading's log-likelihood from its terms (`ContactFilter._support_loglik`)."""
    return place if direction is None else place + direction


def _systematic(logw: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.int64]:
    """Systematic resampling indices (less resampling noise than multinomial draws)."""
    w = np.exp(logw - logw.max())
    edges = np.cumsum(w / w.sum())
    edges[-1] = 1.0
    n = len(w)
    return np.searchsorted(edges, (rng.random() + np.arange(n)) / n)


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
    # a soft wrist's compliance about the contact, 1 / (k + `contact_turn_stiffness`),
    # log-uniform in (lo, hi) (rad/(N·m)); None: not an unknown
    compliance: tuple[float, float] | None = None
    # the grasp calibrated over the episodes since the last re-grasp (`calibration`): each
    # grasp group present with its share, then Gaussian; None: the flat prior above
    grasp: GraspCalibration | None = None

    @classmethod
    def for_config(cls, config: PegInHoleConfig, margin: float = 1.5,
                   compliant: bool = False) -> Prior:
        v = build_config("randomized").variation
        lo, hi = v.rotational_stiffness_range_nm_per_rad
        turn = contact_turn_stiffness_nm_per_rad(config)
        return cls(config.episode.offset_range_m, margin * v.hole_tilt_max_rad,
                   margin * v.grasp_tilt_max_rad, margin * v.grasp_offset_max_m,
                   (1.0 / (margin * hi + turn), 1.0 / (lo / margin + turn)) if compliant
                   else None)

    @property
    def width(self) -> int:
        """The particles' width: `STATE_DIM`, and the compliance when it is an unknown."""
        return STATE_DIM + (self.compliance is not None)

    def sample(self, n: int, rng: np.random.Generator, present: float = 0.5
               ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """`n` particles and which of their components are free (P, 8). Each nuisance (hole
        tilt, grasp tilt, grasp offset) is exactly zero with probability 1 - `present`, else
        uniform over its disc. Why the spike: a calibrated cell (the nominal rows) has its
        nuisances exactly zero, a set a continuous prior gives no particles (a flat face on a
        flat plate would be a relative slope below the fitted flat slope, 1e-4 of the disc).
        Sizes are uniform (the env's draws): a density 1/|v| over each disc (`log_density`)."""
        out = np.zeros((n, self.width))
        free = np.ones((n, self.width), dtype=bool)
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
        if self.compliance is not None:  # a soft wrist's compliance, log-uniform
            lo, hi = np.log(self.compliance)
            out[:, COMPLIANCE] = out[:, 8] * np.exp(rng.uniform(lo, hi, n))
            free[:, COMPLIANCE] = out[:, 8] > 0.5
        if self.grasp is not None:
            grasp, free[:, 4:8] = self.grasp.sample(n, rng, always=present >= 1.0)
            out[:, 4:8] = self._onto_discs(grasp)
            out[:, 9] = 0.0  # not re-grasped: the grasp the pose was taught with
        return out, free

    def _onto_discs(self, grasp: NDArray[np.float64]) -> NDArray[np.float64]:
        """Grasp vectors (P, 4) pulled radially into the prior's discs (a calibration's
        Gaussian tail past a bound would otherwise give particles of zero prior)."""
        out = grasp.copy()
        for k, bound in ((0, self.grasp_tilt_rad), (2, self.grasp_offset_m)):
            size = np.hypot(out[:, k], out[:, k + 1])
            scale = np.minimum(1.0, 0.999 * bound / np.maximum(size, 1e-15))
            out[:, k:k + 2] *= scale[:, None]
        return out

    def log_density(self, x: NDArray[np.float64], free: NDArray[np.bool_]
                    ) -> NDArray[np.float64]:
        """Log prior density (up to a constant) of the free nuisance vectors: -log|v| each
        (a size uniform over [0, bound] in a uniform direction), -inf outside the bounds."""
        out = np.where(self.inside(x), 0.0, -np.inf)
        if self.grasp is not None:
            out += self.grasp.log_density(x[:, 4:8], free[:, 4:8])
        for k in ((2,) if self.grasp is not None else (2, 4, 6)):
            size = np.hypot(x[:, k], x[:, k + 1])
            out -= np.where(free[:, k], np.log(np.maximum(size, 1e-12)), 0.0)
        if self.compliance is not None:
            out -= np.where(free[:, COMPLIANCE],
                            np.log(np.maximum(x[:, COMPLIANCE], 1e-12)), 0.0)
        return out

    def inside(self, x: NDArray[np.float64]) -> NDArray[np.bool_]:
        ok = ((np.abs(x[:, 0]) <= self.offset_m) & (np.abs(x[:, 1]) <= self.offset_m)
              & (np.hypot(x[:, 2], x[:, 3]) <= self.hole_tilt_rad)
              & (np.hypot(x[:, 4], x[:, 5]) <= self.grasp_tilt_rad)
              & (np.hypot(x[:, 6], x[:, 7]) <= self.grasp_offset_m))
        if self.compliance is None:
            return ok
        c = x[:, COMPLIANCE]
        lo, hi = self.compliance
        return ok & ((c == 0) | ((c >= lo) & (c <= hi)))


class ContactFilter:
    """Particles over the unknowns (module docstring), weighted by the probes' readings.

    `use_pose=False` drops the height term (the wrench alone). `spread` widens the fitted
    spreads of the readings (Why: the fit's robust spreads leave out the model's systematic
    errors, and a filter that trusts a 4 µm height too much settles on a wrong hypothesis).
    `guard`, `half_steps`: `best_target`; `recheck`: `_misfits`; `shrink`: `_shrunk`, with
    `risk_plausible` the share of the plausible set a move may take past the limit
    (`risk_plausible_final`: loosened toward it as the probes run out, `guard_limit`).
    Why a resample-move step: the unknowns are fixed over the episode, so plain resampling
    would only copy particles; each resampled particle takes Metropolis moves scored on the
    whole history."""

    def __init__(self, model: ContactFilterModel, config: PegInHoleConfig, prior: Prior,
                 n_particles: int, rng: np.random.Generator, use_pose: bool = True,
                 moves: int = 4, pool: int = 8, spread: float = 1.0, guard: bool = False,
                 half_steps: bool = False, recheck: bool = False, shrink: bool = False,
                 risk_plausible: float = RISK_PLAUSIBLE,
                 risk_plausible_final: float | None = None, rocking: bool = False,
                 whole_search: bool = False, chord_share: float = 0.0) -> None:
        if risk_plausible_final is not None and not guard:
            raise ValueError("risk_plausible_final loosens the plausible-set guard: it needs "
                             "guard=True")
        for name, share in (("risk_plausible", risk_plausible),
                            ("risk_plausible_final", risk_plausible_final)):
            if share is not None and not 0.0 <= share <= 1.0:
                raise ValueError(f"{name} is a share of the plausible set, in [0, 1]; "
                                 f"got {share}")
        self.model, self.config, self.prior = model, config, prior
        self.guard, self.half_steps = guard, half_steps
        self.shrink, self.risk_plausible = shrink, risk_plausible
        self.risk_plausible_final = risk_plausible_final
        self.rocking, self.chord_share = rocking, chord_share
        self.whole_search, self._tempering_whole = whole_search, False
        self.whole_search_wins = 0  # how many `_search_whole_history` calls replaced the particles
        self.last_tilt = np.zeros(2)  # the tilt of the probe `best_target` chose (rad)
        geometry = self.geometry = Geometry.from_config(config)
        self.levers = model.levers(geometry)
        self.rng, self.use_pose, self.moves, self.pool = rng, use_pose, moves, pool
        self.restarts, self.max_restarts = 0, 2 + int(recheck)
        self.recheck, self._restarting = recheck, False
        self.spread = spread
        # the support's spread at the GAC's steady force (the misfit test, the active choice)
        self.typical_support_std_m = float(model.support_std_m(config,
                                                               gac_steady_force_n(config)))
        self._prior_offsets = prior.sample(2000, np.random.default_rng(0))[0][:, 0:2]
        # the guard's offsets: a fixed uniform draw over the prior's square
        self._plausible_o = prior.sample(PLAUSIBLE_DRAWS, np.random.default_rng(1))[0][:, 0:2]
        if model.compliant_contact_ != (prior.compliance is not None):
            raise ValueError("a compliant contact model needs a prior over the wrist's "
                             "compliance (Prior.for_config(..., compliant=True)), and a rigid "
                             "one none")
        self._local_step = (np.append(_LOCAL_STEP, COMPLIANCE_STEP)
                            if prior.compliance is not None else _LOCAL_STEP)
        self.particles, self.free = prior.sample(n_particles, rng)
        self.loglik = np.zeros(n_particles)  # each particle's log-likelihood of the history
        self.logw = np.zeros(n_particles)  # importance weights since the last resample
        self.readings: list[Reading] = []

    def tip_over_hole(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """u0: each particle's tip minus hole, x y (m), at the reset's commanded pose."""
        shift = tip_shift(x[:, 6:8], x[:, 4:6], self.geometry.peg_length_m)
        return x[:, 0:2] + x[:, 9:10] * shift

    def _reading_loglik(self, x: NDArray[np.float64], r: Reading) -> NDArray[np.float64]:
        """One reading's log-likelihood under each particle. A rocking probe (`Reading.tilt`
        not zero) tilts the peg by the grasp's tilt plus the rock's (`rock_tilt`) and is read
        by its height and whether it inserted only: its wrench comes in the turned sensor
        frame, and the contact model's support of a rocked face was not checked against the
        env (the height was, to 2 µm: results/CONTACT_FILTER.md)."""
        m, geo = self.model, self.geometry
        tilt = np.asarray(r.tilt, dtype=float) if any(r.tilt) else None
        u = self.tip_over_hole(x) + r.moved
        p = contact_model(u, x[:, 2:4], self._peg_tilt(x, tilt), geo, self.levers, x[:, 8],
                          self._compliance(x, r.force_n))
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
            predicted = p.height + self._flange_over_tip(x, tilt) + m.height_offset_m(x[:, 8])
            err = np.abs(r.flange_z - np.where(contact, predicted, 0.0))
            out += np.where(contact, robust_log_density(err, self.spread * m.height_std_m(x[:, 8]),
                                                         m.outlier_fraction_, 1, 1e-3),
                            np.log(m.outlier_fraction_ / 1e-3))
        if tilt is not None:
            return out
        beta = p.flat_share(m.flat_slope_)
        support = m.support_shift(tip_shift(x[:, 6:8], x[:, 4:6], length), u, beta,
                                  x[:, 8]) + p.support(m.flat_slope_)
        # a flat contact's extra spread under the hypothesis' grasp offset (0 without the option)
        flat_grasp = m.flat_grasp_std_m(np.hypot(x[:, 6], x[:, 7]), x[:, 8])
        sigma = self.spread * m.support_std_m(self.config, r.force_n, beta, flat_grasp)
        # the direction's noise: the sensor's, and a flat contact's grasp-offset share
        noise = np.hypot(support_noise_m(self.config, r.force_n), beta * flat_grasp)
        floor = np.log(m.outlier_fraction_ / span ** 2)  # no contact: an outlier's density
        place, direction = self._support_loglik(r.support, support, sigma, noise)
        if self.chord_share <= 0:  # the point contact alone (added in this order: as before)
            out += np.where(contact, place, floor)
            if direction is not None:
                out += np.where(contact, direction, 0.0)
            return out
        # a crossing contact's face may rest anywhere on its chord (`_nearest_on_chord`): a
        # mixture of the point and a density spread along the chord's length
        terms = _summed(place, direction)
        near, chord_m = _nearest_on_chord(support, r.support, p, beta)
        root = np.sqrt(2.0 * np.pi) * sigma
        spread = _summed(*self._support_loglik(r.support, near, sigma, noise)) - np.log(
            np.maximum(chord_m, root) / root)
        terms = np.where(p.crossing, np.logaddexp(np.log1p(-self.chord_share) + terms,
                                                  np.log(self.chord_share) + spread), terms)
        out += np.where(contact, terms, floor)
        return out

    def _support_loglik(self, measured: NDArray[np.float64], support: NDArray[np.float64],
                        sigma: NDArray[np.float64], noise: NDArray[np.float64]
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        """The measured support point's log-likelihood about each predicted `support`, in
        its two terms: its place (robust, spread `sigma`) and, with a fitted concentration,
        its direction (None without one)."""
        m = self.model
        err = np.hypot(*(measured - support).T)
        place = robust_log_density(err, sigma, m.outlier_fraction_, 2,
                                   2 * self.geometry.peg_radius_m)
        if m.direction_kappa_ <= 0:
            return place, None
        return place, m.direction_loglik(measured, support, noise)

    def _compliance(self, x: NDArray[np.float64], force_n: float
                    ) -> NDArray[np.float64] | None:
        """Each particle's compliance F/k (rad/m; `contact_model`) under a contact force
        `force_n`, or None where the particles carry none (a rigid contact model)."""
        if x.shape[1] <= COMPLIANCE:
            return None
        return max(force_n, 0.0) * x[:, COMPLIANCE]

    @staticmethod
    def _peg_tilt(x: NDArray[np.float64], tilt: NDArray[np.float64] | None
                  ) -> NDArray[np.float64]:
        """The peg's tilt in each particle: the grasp's, plus a rocking probe's (`tilt`)."""
        return x[:, 4:6] if tilt is None else x[:, 4:6] + rock_tilt(tilt)

    def _flange_over_tip(self, x: NDArray[np.float64], tilt: NDArray[np.float64] | None
                         ) -> NDArray[np.float64]:
        """The flange's height over the peg tip in each particle (m): L cos|g| level, or
        `rocked_flange_height` under a rocking probe's `tilt`."""
        length = self.geometry.peg_length_m
        if tilt is None:
            return length * np.cos(np.hypot(x[:, 4], x[:, 5]))
        return rocked_flange_height(tip_shift(x[:, 6:8], x[:, 4:6], length), x[:, 4:6], tilt,
                                    length)

    def history_loglik(self, x: NDArray[np.float64], last_power: float = 1.0
                       ) -> NDArray[np.float64]:
        """Log-likelihood of the readings so far, the newest raised to `last_power`."""
        total = np.zeros(len(x))
        for k, r in enumerate(self.readings):
            power = last_power if k == len(self.readings) - 1 else 1.0
            if power:
                total += power * self._reading_loglik(x, r)
        return total

    def _split_loglik(self, x: NDArray[np.float64]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The history's log-likelihood in the two parts the tempering weighs: the part at
        full power and the part being tempered in (the newest reading; the whole history
        during `_search_whole_history`)."""
        if self._tempering_whole:
            return np.zeros(len(x)), self.history_loglik(x)
        return self.history_loglik(x, 0.0), self._reading_loglik(x, self.readings[-1])

    def update(self, reading: Reading) -> None:
        """Add a reading by tempering (Why: a precise reading against particles drawn from a
        wide prior would leave one survivor): its likelihood is raised to powers rising to 1,
        each step as large as keeps `ESS_FRACTION` of the particles effective; they are
        resampled (systematically) below it, and moved at every step."""
        self.readings.append(reading)
        power = 0.0
        if len(self.readings) == 1 and self.pool > 1:
            # The first reading picks its particles from a larger draw of the prior (Why: its
            # posterior is often several modes, and a mode the first particles miss is lost).
            power, _ = self._draw_from_pool(lambda x: self._reading_loglik(x, reading))
        previous = self.loglik.copy()
        increment = self._reading_loglik(self.particles, reading)
        if power > 0:
            previous, increment = self._move(previous, increment, power)
        previous, increment = self._temper(previous, increment, power)
        self.loglik = previous + increment
        if (self.restarts < self.max_restarts and not (self.recheck and self._restarting)
                and self._misfits(increment)):
            self._restart()
        if self.whole_search and not self._restarting and len(self.readings) >= 2:
            self._search_whole_history()

    def _draw_from_pool(self, loglik: Callable[[NDArray[np.float64]], NDArray[np.float64]]
                        ) -> tuple[float, NDArray[np.float64]]:
        """Replace the particles by as many picked from a draw of `pool` times them from the
        prior, weighted by `loglik` raised to the largest power that keeps that many
        effective; returns the power and the picked particles' `loglik`."""
        n = len(self.particles)
        pool, free = self.prior.sample(self.pool * n, self.rng)
        gain = loglik(pool)
        power = self._tempering_step(np.zeros(len(pool)), gain, 1.0, target=float(n))
        index = _systematic(power * gain, self.rng)[
            self.rng.permutation(len(pool))[:n] % len(pool)]
        self.particles, self.free = pool[index], free[index]
        self.logw = np.zeros(n)
        return power, gain[index]

    def _temper(self, previous: NDArray[np.float64], increment: NDArray[np.float64],
                power: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Raise `increment`'s power from `power` to 1 in steps that keep `ESS_FRACTION` of
        the particles effective, resampling below it and moving the particles at every step;
        returns their full-power and tempered log-likelihoods."""
        n = len(self.particles)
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
        return previous, increment

    def _search_whole_history(self) -> None:
        """Search the whole history again, from a fresh draw of `pool` times the particles
        from the prior tempered in one pass, and keep that search if its best particle
        explains the history better than the particles' best. Why: read one probe at a
        time, a hypothesis the first reading weighs at 0.05 (a grasp offset against the
        hole on the mirror side, 10 mm or more from the hole) dies out at the first
        resampling, and the readings that later favour it by 20 nats (rocking probes) find no
        particle there (results/CONTACT_FILTER.md)."""
        saved = (self.particles, self.free, self.loglik, self.logw)
        power, gain = self._draw_from_pool(self.history_loglik)
        self._tempering_whole = True
        try:
            previous, increment = self._move(np.zeros(len(gain)), gain, power)
            previous, increment = self._temper(previous, increment, power)
        finally:
            self._tempering_whole = False
        self.loglik = previous + increment
        if self.loglik.max() <= saved[2].max():
            self.particles, self.free, self.loglik, self.logw = saved
        else:
            self.whole_search_wins += 1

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
        sigma = self.spread * self.typical_support_std_m
        value = float(robust_log_density(np.array([3 * sigma]), sigma,
                                          m.outlier_fraction_, 2, span)[0])
        if self.use_pose:
            std = m.widest_height_std_m
            value += float(robust_log_density(np.array([4 * self.spread * std]),
                                               self.spread * std,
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

    def guard_limit(self) -> float:
        """The share of the guard's set (the plausible set with `guard`, else the prior's
        offsets) the next move may take past the limit. With `risk_plausible_final` it rises
        from `risk_plausible` after `RAMP_HOLD_READINGS` readings, linearly in the readings,
        to `risk_plausible_final` for the episode's last probe (max_probes - 1 readings).
        Why: a divergence and a last probe that misses both end the episode unsuccessful,
        so the price of a risky move falls as the probes run out, while a cautious one spent
        late leaves the episode out of probes (results/CONTACT_FILTER.md: under the FT 300's
        wide posteriors the 2 % guard's ring steps run out of probes)."""
        if not self.guard:
            return RISK_PRIOR
        final = self.risk_plausible_final
        last = self.config.episode.max_probes - 1
        if final is None or last <= RAMP_HOLD_READINGS:
            return self.risk_plausible
        share = (len(self.readings) - RAMP_HOLD_READINGS) / (last - RAMP_HOLD_READINGS)
        share = min(max(share, 0.0), 1.0)
        return self.risk_plausible + share * (final - self.risk_plausible)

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
        for k in range(self.moves):
            if k % 2 == 0:  # a jump along the difference of two particles
                gamma = (1.0, 0.5)[(k // 2) % 2]
                a, b = self.rng.integers(0, n, n), self.rng.integers(0, n, n)
                step = gamma * (x[a] - x[b])
            else:  # a local random-walk step, coarse to fine
                scale = (1.0, 0.3, 0.1)[(k // 2) % 3]
                step = self.rng.normal(0.0, 1.0, x.shape) * scale * self._local_step
            proposal = x + step * free
            prior_new = self.prior.log_density(proposal, free)
            inside = np.isfinite(prior_new)
            new_prev = np.full(n, -np.inf)
            new_inc = np.zeros(n)
            new_prev[inside], new_inc[inside] = self._split_loglik(proposal[inside])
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
        value, and on and off are equally likely a priori; a calibrated grasp adds its prior
        odds, and keeps the re-grasp flag at 0). Why: without it a hypothesis
        (say, "the grasp is offset") that the first resamplings lose never comes back, and
        the filter can settle in a wrong one that its outlier term tolerates."""
        n = len(x)
        group = self.rng.integers(0, 5, n)
        fresh, fresh_free = self.prior.sample(n, self.rng, present=1.0)
        proposal, proposal_free = x.copy(), free.copy()
        # with a calibrated grasp, turning its groups on or off is weighed by the calibration's
        # prior odds (the fresh value is drawn from it, so only the odds stay in the ratio)
        calibrated = self.prior.grasp
        log_odds = np.zeros(n)
        for g, k in enumerate((2, 4, 6)):
            pick = group == g
            on = pick & ~free[:, k]
            off = pick & free[:, k]
            if calibrated is not None and k != 2:
                p = calibrated.present[(k - 4) // 2]
                log_odds += np.where(on, np.log(p / (1 - p)), 0.0)
                log_odds += np.where(off, np.log((1 - p) / p), 0.0)
            proposal[on, k:k + 2] = fresh[on, k:k + 2]
            proposal_free[on, k:k + 2] = True
            proposal[off, k:k + 2] = 0.0
            proposal_free[off, k:k + 2] = False
        for g, k in ((3, 8), (4, 9)):
            if calibrated is not None and k == 9:  # not re-grasped (`GraspCalibration`)
                continue
            pick = group == g
            proposal[pick, k] = 1.0 - x[pick, k]
        if x.shape[1] > COMPLIANCE:  # a wrist turned soft takes a compliance from the prior
            pick = group == 3
            proposal[pick, COMPLIANCE] = proposal[pick, 8] * fresh[pick, COMPLIANCE]
            proposal_free[pick, COMPLIANCE] = proposal[pick, 8] > 0.5
        del fresh_free
        new_prev, new_inc = self._split_loglik(proposal)
        accept = (np.log(self.rng.random(n)) < new_prev + power * new_inc
                  - previous - power * increment + log_odds)
        return (np.where(accept[:, None], proposal, x),
                np.where(accept[:, None], proposal_free, free),
                np.where(accept, new_prev, previous), np.where(accept, new_inc, increment))

    def predict(self, x: NDArray[np.float64], moved: NDArray[np.float64],
                tilt: NDArray[np.float64] | None = None
                ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Each particle's reading of a probe with the tip moved by `moved` (m) from the
        reset's commanded pose: flange height (m), support point (m) and inserted. With a
        rocking `tilt` (rx, ry; rad) the support is not modelled (`_reading_loglik`): zero."""
        m, geo = self.model, self.geometry
        u = self.tip_over_hole(x) + moved
        if tilt is not None and not np.any(tilt != 0):
            tilt = None
        p = contact_model(u, x[:, 2:4], self._peg_tilt(x, tilt), geo, self.levers, x[:, 8],
                          self._compliance(x, gac_steady_force_n(self.config)))
        height = (np.where(p.fits, 0.0, p.height) + self._flange_over_tip(x, tilt)
                  + m.height_offset_m(x[:, 8]))
        if tilt is not None:
            return height, np.zeros((len(x), 2)), self.inserts(u)
        beta = p.flat_share(m.flat_slope_)
        support = m.support_shift(tip_shift(x[:, 6:8], x[:, 4:6], geo.peg_length_m), u, beta,
                                  x[:, 8]) + p.support(m.flat_slope_)
        return height, support, self.inserts(u)

    def inserts(self, u: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether a tip at `u` over the hole (x y, m; `tip_over_hole` plus a move) goes in:
        within the measured capture radius."""
        return np.hypot(u[:, 0], u[:, 1]) < self.geometry.capture_radius_m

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
        or more than `guard_limit()` of the plausible set (`guard`, `plausible_offsets`;
        without it `RISK_PRIOR` of the prior's offsets); if none is left, the least risky.
        The chosen target's two risks are kept in `last_risks`, and the plausible set they
        were measured on in `last_plausible` (a fresh `plausible_offsets` call draws other
        nuisances)."""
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
        tilts = np.zeros_like(holes)
        if self.rocking and self.hole_spread() > WIDE_POSTERIOR_M:
            rocks = self._rock_tilts()
            holes = np.vstack([holes, np.repeat(self.readings[-1].moved[None], len(rocks), 0)])
            tilts = np.vstack([tilts, rocks])
        plausible_o, plausible_w = self.plausible_offsets() if self.guard else (None, None)
        self.last_plausible = (plausible_o, plausible_w)
        scale_h = 3.0 * self.model.height_std_m_
        scale_c = 2.0 * self.typical_support_std_m
        best, best_score, best_risks = None, np.inf, (0.0, 0.0)
        safest, lowest, safest_risks = mean, np.inf, (0.0, 0.0)
        limit = self.guard_limit()
        prior_o = self._prior_offsets
        best_tilt = np.zeros(2)
        for t, tilt in zip(holes, tilts, strict=True):
            risk_post = _share_past(sub[:, 0:2], t, safe_radius_m)
            risk_prior = (_share_past(prior_o, t, safe_radius_m) if plausible_o is None
                          else _share_past(plausible_o, t, safe_radius_m, plausible_w))
            if risk_post + risk_prior < lowest:
                safest, lowest, safest_risks = t, risk_post + risk_prior, (risk_post,
                                                                          risk_prior)
            if risk_post > RISK_POSTERIOR or risk_prior > limit:
                continue
            height, support, inserted = self.predict(sub, t, tilt)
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
                best_tilt = tilt
        self.last_risks = safest_risks if best is None else best_risks
        self.last_tilt = best_tilt if best is not None else np.zeros(2)
        target = safest if best is None else best
        if np.any(self.last_tilt != 0):
            return target  # a rocking probe where the tip is: nothing to pull back
        return self._shrunk(target, safe_radius_m) if self.shrink else target

    def _rock_tilts(self) -> NDArray[np.float64]:
        """The rocking probes' tilts (rx, ry; rad) not yet read at the tip's place: the face's
        lowest edge point toward each of `ROCK_DIRECTIONS` azimuths (`rock_tilt`'s inverse).
        Why: 10 mm or more from the hole one wrench cannot tell a grasp offset from the face
        overhanging the hole on the other side; the edge point dipping over the hole can."""
        here = self.readings[-1].moved
        angles = np.arange(ROCK_DIRECTIONS) * 2 * np.pi / ROCK_DIRECTIONS
        tilts = ROCK_RAD * np.column_stack([-np.sin(angles), np.cos(angles)])
        done = [np.asarray(r.tilt) for r in self.readings
                if np.any(np.asarray(r.tilt) != 0) and np.hypot(*(r.moved - here)) <= REPEAT_GAP_M]
        fresh = [t for t in tilts if not any(np.allclose(t, d, atol=1e-9) for d in done)]
        return np.array(fresh).reshape(-1, 2)

    def _shrunk(self, target: NDArray[np.float64], safe_radius_m: float
                ) -> NDArray[np.float64]:
        """The chosen move pulled back toward the tip's place (`SHRINK_SHARES`) until it takes
        at most `RISK_POSTERIOR` of the weighted particles and the guard's share of its set (the
        plausible set, or the prior's offsets) past the safe radius. Why: the candidates are
        screened on a subsample, and when none passes the least risky one is still a gamble
        (from a corner start, a 2-4 mm wrong move diverges); a shorter move toward it keeps
        most of what it reads. `last_risks` becomes the returned move's."""
        here = self.readings[-1].moved
        w = self.weights()
        offsets, plausible_w = self.last_plausible
        limit = self.guard_limit()
        for share in SHRINK_SHARES:
            t = here + share * (target - here)
            risk_post = _share_past(self.particles[:, 0:2], t, safe_radius_m, w)
            risk_set = (_share_past(self._prior_offsets, t, safe_radius_m) if offsets is None
                        else _share_past(offsets, t, safe_radius_m, plausible_w))
            if risk_post <= RISK_POSTERIOR and risk_set <= limit:
                break
        self.last_risks = (risk_post, risk_set)
        return t
