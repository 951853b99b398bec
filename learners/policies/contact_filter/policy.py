"""The contact-filter policy and its one training recipe (`pih fit-filter`)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from learners.data.probe_sequences import POSE_SIZE, collect_sequences
from learners.policies.contact_filter.belief import RISK_PLAUSIBLE, ContactFilter, Prior
from learners.policies.contact_filter.calibration import (
    GraspCalibration,
    calibrate_from_insertion,
)
from learners.policies.contact_filter.geometry import Geometry
from learners.policies.contact_filter.measurement import ContactFilterModel, read_probe
from peg_env.config import PegInHoleConfig, at_cad_geometry, build_config
from peg_env.scene import tilt_flange_shift


def recipe_config(config: PegInHoleConfig | None = None) -> PegInHoleConfig:
    """The training recipe's configuration for a cell: the randomized preset (every
    per-episode draw, the real sensor and robot) at `config`'s CAD geometry (radii,
    clearance, chamfer, length), with no fixed tilt or grasp error of its own."""
    return at_cad_geometry(build_config("randomized"), config or PegInHoleConfig())


def fit_filter(config: PegInHoleConfig | None = None, n_probes: int = 1200, seed: int = 0,
               grasp_spread: bool = False, grasp_gain: bool = False, compliant: bool = False,
               wrist_height: bool = False
               ) -> tuple[ContactFilterModel, dict[str, NDArray[np.float64]]]:
    """The whole recipe: collect `n_probes` probes under `recipe_config(config)` and fit
    (`grasp_spread`, `grasp_gain`, `compliant`, `wrist_height`: `ContactFilterModel`'s
    options)."""
    recipe = recipe_config(config)
    data = collect_sequences(recipe, n_probes, seed)
    model = ContactFilterModel(grasp_spread=grasp_spread, grasp_gain=grasp_gain,
                               compliant=compliant, wrist_height=wrist_height)
    return model.fit(data, recipe), data


class ContactFilterPolicy:
    """Probe at the estimate, then after each probe update the contact filter and put the tip
    where the posterior says the hole is (`active`: at the candidate probe expected to leave
    the least spread of the hole's place, `ContactFilter.best_target`).

    Ablation switches (issue 20): `use_pose` (the contact height), `use_history` (False: the
    posterior from the last probe alone, as a one-wrench reader), `active`; the divergence
    guard's options (`guard`, `half_steps`, `recheck`, `shrink`, `risk_plausible`,
    `risk_plausible_final`: `ContactFilter`); `rocking`: rocking probes among the candidates
    (`episode.tilt_action`, which `evaluate_policies` switches on for it: the action is then
    (dx, dy, rx, ry)); `whole_search`: the filter searches the whole history again after
    each probe (`ContactFilter._search_whole_history`); `chord_share`: `ContactFilter`'s;
    `reach_past_start`: a move beyond the 14 mm clamp around the start is kept when the
    posterior's mean error puts it within the limit of the taught pose; `calibrate_grasp`:
    on a cell that does not re-grasp between episodes, the grasp's posterior after each
    inserted episode is the next episode's prior over it (`calibration`; `end_episode`), so
    the episodes' order matters (`learns_across_episodes`: `evaluate_policies` runs them in
    order).
    Deterministic: the particles are drawn from `seed` at every `reset`. Reads `obs[:6]` (the
    wrench) and `obs[-6:]` (the pose, `episode.observe_pose`); nothing from `info`, and from
    the episode's end only whether the peg went in."""

    name = "contact-filter"
    needs_pose = True

    def __init__(self, model: ContactFilterModel, config: PegInHoleConfig,
                 n_particles: int = 4000, seed: int = 0, use_pose: bool = True,
                 use_history: bool = True, active: bool = True, moves: int = 4,
                 candidates: int = 40, prior_margin: float = 1.5, spread: float = 1.0,
                 guard: bool = False, half_steps: bool = False, recheck: bool = False,
                 shrink: bool = False, risk_plausible: float = RISK_PLAUSIBLE,
                 risk_plausible_final: float | None = None, rocking: bool = False,
                 whole_search: bool = False, chord_share: float = 0.0,
                 reach_past_start: bool = False, calibrate_grasp: bool = False) -> None:
        self.whole_search, self.chord_share = whole_search, chord_share
        # the robot knows whether it re-grasps between episodes (the variation's grasp draws)
        v = config.variation
        self.calibrate_grasp = calibrate_grasp and not (v.grasp_offset_max_m > 0
                                                        or v.grasp_tilt_max_rad > 0)
        self.calibration: GraspCalibration | None = None
        self.calibrated_episodes = 0  # inserted episodes that updated the calibration
        self.reach_past_start = reach_past_start
        self.guard, self.half_steps, self.recheck = guard, half_steps, recheck
        self.rocking = self.needs_tilt = rocking
        self.shrink, self.risk_plausible = shrink, risk_plausible
        self.risk_plausible_final = risk_plausible_final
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
        self.prior = Prior.for_config(config, prior_margin, model.compliant_contact_)
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._reference: NDArray[np.float64] | None = None
        self._tilt = np.zeros(2)  # the wrist's tilt for the probe just read (rad)
        self._moved = np.zeros(2)  # the tip's commanded move from the reset's pose (m)
        if self.calibrate_grasp:
            self.prior = replace(self.prior, grasp=self.calibration)
        self.filter = self._new_filter()

    @property
    def learns_across_episodes(self) -> bool:
        """Whether an episode's actions depend on the episodes before it (`evaluate_policies`
        then runs them in order, in one process)."""
        return self.calibrate_grasp

    def end_episode(self, inserted: bool) -> None:
        """The episode is over (`inserted`: the peg went in, which the robot senses). With
        `calibrate_grasp`, an insertion updates the grasp's calibration: the filter's last
        belief, kept where it puts the hole under the probe that inserted."""
        if not (self.calibrate_grasp and inserted and self.filter.readings):
            return
        f = self.filter
        here = f.inserts(f.tip_over_hole(f.particles) + self._moved)
        calibration = calibrate_from_insertion(f.particles, f.free, f.weights(), here)
        if calibration is not None:
            self.calibration = calibration
            self.calibrated_episodes += 1

    def _new_filter(self) -> ContactFilter:
        return ContactFilter(self.model, self.config, self.prior, self.n_particles, self._rng,
                             self.use_pose, self.moves, spread=self.spread,
                             guard=self.guard, half_steps=self.half_steps,
                             recheck=self.recheck, shrink=self.shrink,
                             risk_plausible=self.risk_plausible,
                             risk_plausible_final=self.risk_plausible_final,
                             rocking=self.rocking, whole_search=self.whole_search,
                             chord_share=self.chord_share)

    def _within_limit(self, target: NDArray[np.float64], limit: float) -> bool:
        """Whether the move `target` keeps the commanded pose within `limit` of the taught
        pose under the posterior's mean error o (the env's divergence rule). Why
        (`reach_past_start`): after a re-grasp the hole lies at the tip's shift from where o
        puts it, up to 16 mm from the start on the randomized rows, and a move clamped to
        14 mm of the start stops short of it (results/CONTACT_FILTER.md, the chord contact)."""
        f = self.filter
        return bool(np.hypot(*(f.weights() @ f.particles[:, 0:2] + target)) <= limit)

    def act(self, obs: NDArray[np.float32], info: dict[str, Any]) -> NDArray[np.float64]:
        pose = np.asarray(obs[-POSE_SIZE:], dtype=float)
        if self._reference is None:  # the reset's hover pose: probe at the estimate first
            self._reference = pose[0:2].copy()
            return np.zeros(4 if self.rocking else 2)
        length = self.geometry.peg_length_m
        reading = read_probe(obs, self._reference, length, tilt=tuple(self._tilt))
        if not self.use_history:
            self.filter = self._new_filter()
        self.filter.update(reading)
        safe = self.config.episode.divergence_limit_m - 5e-4
        target = self.filter.best_target(self.candidates, self.active, safe)
        limit = self.config.episode.divergence_limit_m - 1e-3
        size = np.hypot(*target)
        if size > limit and not (self.reach_past_start and self._within_limit(target, limit)):
            target *= limit / size  # never command past the divergence limit around the estimate
        bound = self.config.episode.max_action_m
        tool = pose[0:2] - (tilt_flange_shift(self._tilt, length) if self.rocking else 0.0)
        move = np.clip(self._reference + target - tool, -bound, bound)
        self._moved = tool + move - self._reference
        if not self.rocking:
            return move
        self._tilt = self.filter.last_tilt.copy()
        return np.concatenate([move, self._tilt])
