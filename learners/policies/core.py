"""Insertion policies for PegInHole-v0, all behind one small interface.

A policy maps the probe's quasi-static wrench to the next lateral correction (m):
`reset()` at the start of an episode, `act(obs, info) -> action`. Only the first six
observation entries (the wrench) are used, so the policies work with or without
`observe_correction`. `info` is passed for policies that track their own history; none of these
read the privileged `info["offset"]`, except `oracle`, a ceiling rather than a method.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from learners.models.gp import MisalignmentModel
from learners.policies.analytic import AnalyticPolicy
from learners.policies.contact_filter.belief import CHORD_SHARE
from learners.policies.step_rule import HalveOnFlip
from peg_env.config import PegInHoleConfig


class Policy(Protocol):
    name: str

    def reset(self) -> None: ...

    def act(self, obs: NDArray[np.float32], info: dict[str, Any]) -> NDArray[np.float64]: ...


class LfDPolicy:
    """The paper's "LfD" baseline: trust the DMP's goal, never correct."""

    name = "lfd"

    def reset(self) -> None:
        pass

    def act(self, obs: NDArray[np.float32], info: dict[str, Any]) -> NDArray[np.float64]:
        return np.zeros(2)


# The finest sign step: below it a step no longer moves the peg measurably against the
# wrist's lateral compliance and the controller's repeatability (m).
MIN_SIGN_STEP_M = 0.00025


class SignSteps:
    """Per-axis unit steps against a predicted sign, halved on an axis whenever its predicted
    sign flips (the peg has crossed the hole on that axis), down to `min_step_m`."""

    def __init__(self, step_m: float, adaptive: bool, min_step_m: float = MIN_SIGN_STEP_M
                 ) -> None:
        if step_m <= 0 or min_step_m <= 0:
            raise ValueError("step_m and min_step_m must be > 0")
        self.step_m, self.adaptive, self.min_step_m = step_m, adaptive, min_step_m
        self._halving = HalveOnFlip()
        self.reset()

    def reset(self) -> None:
        self._halving.reset()
        self.steps = np.full(2, self.step_m)

    def __call__(self, sign: NDArray[np.int64], axes: NDArray[np.bool_] | None = None
                 ) -> NDArray[np.float64]:
        """Correction for the axes selected (all by default); others get 0 and keep state."""
        axes = np.ones(2, bool) if axes is None else axes
        scale = self._halving(sign, axes)
        if self.adaptive:
            self.steps = np.maximum(self.step_m * scale, self.min_step_m)
        return np.where(axes, -sign * self.steps, 0.0)


class _CorrectAfterFirstProbe:
    """Shared episode logic of the GP policies: probe at the estimate first, then correct."""

    def reset(self) -> None:
        self._started = False

    def act(self, obs: NDArray[np.float32], info: dict[str, Any]) -> NDArray[np.float64]:
        if not self._started:
            self._started = True
            return np.zeros(2)
        return self._correct(np.asarray(obs[:6], dtype=float)[None])

    def _correct(self, wrench: NDArray[np.float64]) -> NDArray[np.float64]:
        raise NotImplementedError


class GPSignPolicy(_CorrectAfterFirstProbe):
    """The paper's LfD+SL controller: per axis, a unit step against the classifier's sign.

    The first action is (0, 0): probe at the estimate. After each probe the GP classifier
    predicts the sign of the offset on x and y and the policy moves `step_m` (paper: 2 mm) the
    other way. With `adaptive=True` (the paper: the step "can be adaptively changed based on the
    successive steps") an axis's step halves whenever its predicted sign flips, so the peg
    closes in on the hole instead of hopping across it; `min_step_m` bounds the halving.
    """

    name = "gp-sign"

    def __init__(self, model: MisalignmentModel, step_m: float = 0.002, adaptive: bool = True,
                 min_step_m: float = MIN_SIGN_STEP_M) -> None:
        self.model = model
        self.step_m = step_m
        self.adaptive = adaptive
        self.min_step_m = min_step_m
        self._steps = SignSteps(step_m, adaptive, min_step_m)
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._steps.reset()

    def _correct(self, wrench: NDArray[np.float64]) -> NDArray[np.float64]:
        return self._steps(self.model.predict_sign(wrench)[0])


class GPRegressionPolicy(_CorrectAfterFirstProbe):
    """Ours: move by the regressors' predicted offset, falling back to sign steps when unsure.

    The correction is -mean, shrunk by `gain` and clipped to `max_step_m`. Where the predictive
    standard deviation on an axis exceeds `max_std_m` the regressor is not trusted there and the
    policy takes a classifier sign step instead, starting at `fallback_step_m` and halving when
    that axis's sign flips (near the hole, where no training probe rests on the rim, the
    regressor is unsure and fixed sign steps would hop across the hole forever).
    """

    name = "gp-regression"

    def __init__(self, model: MisalignmentModel, gain: float = 1.0, max_step_m: float = 0.01,
                 max_std_m: float = 0.002, fallback_step_m: float = 0.002) -> None:
        if not 0 < gain <= 1.5 or max_step_m <= 0 or max_std_m <= 0 or fallback_step_m <= 0:
            raise ValueError("gain must lie in (0, 1.5]; step and std bounds must be > 0")
        self.model = model
        self.gain = gain
        self.max_step_m = max_step_m
        self.max_std_m = max_std_m
        self.fallback_step_m = fallback_step_m
        self._fallback = SignSteps(fallback_step_m, True)
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._fallback.reset()

    def _correct(self, wrench: NDArray[np.float64]) -> NDArray[np.float64]:
        mean, std = self.model.predict_offset(wrench, return_std=True)
        correction = np.clip(-self.gain * mean[0], -self.max_step_m, self.max_step_m)
        unsure = std[0] > self.max_std_m
        if unsure.any():
            fallback = self._fallback(self.model.predict_sign(wrench)[0], unsure)
            correction = np.where(unsure, fallback, correction)
        return correction


class GPTransientPolicy(GPRegressionPolicy):
    """gp-regression on probes that stop early: the env runs the `contact_time` stop rule
    (`probe.stop_rule`, `probe.contact_time_s`) and the model was trained on probes collected
    with the same rule, so each probe costs the contact time instead of the GAC's convergence
    (about 0.6 s). The model file's config hash ties it to that rule: `pih evaluate` refuses
    it with an env that waits for convergence."""

    name = "gp-transient"


class OraclePolicy:
    """Not a method but a ceiling: it reads the privileged `info["tip_offset"]` (where the peg
    tip, as actually grasped, is above the hole) and moves the tip onto the hole's top centre,
    again after every probe that did not insert. What it cannot insert fails on the physics
    (jamming, the capture radius, a tilt), not on reading the wrench."""

    name = "oracle"

    def reset(self) -> None:
        pass

    def act(self, obs: NDArray[np.float32], info: dict[str, Any]) -> NDArray[np.float64]:
        return -np.asarray(info["tip_offset"], dtype=float)


class SpiralSearchPolicy:
    """The industrial baseline: probe at the estimate, then slide over the surface along an
    Archimedean spiral r = pitch·θ/2π around it under the GAC until the peg drops in.

    It does not fit the probe-per-step interface, so it runs its own episode loop: one
    `env.step((0, 0))`, then one `env.unwrapped.slide(path)`; compare it with the others in
    simulated time to insertion, not in probes. Failure reasons are the env's ("diverged",
    "unstable", ...) or the spiral's own: "unconverged" (the first probe never settled on the
    surface), "max_radius" (the spiral reached `max_radius_m`) and "timeout".
    """

    name = "spiral"

    def __init__(self, pitch_m: float = 0.0009, speed_m_per_s: float = 0.01,
                 max_radius_m: float = 0.015, timeout_s: float = 120.0) -> None:
        if not 0 < pitch_m or speed_m_per_s <= 0 or max_radius_m <= 0 or timeout_s <= 0:
            raise ValueError("pitch, speed, max radius and timeout must be > 0")
        self.pitch_m = pitch_m
        self.max_radius_m = max_radius_m
        self.speed_m_per_s = speed_m_per_s
        self.timeout_s = timeout_s

    def reset(self) -> None:
        pass

    def act(self, obs: NDArray[np.float32], info: dict[str, Any]) -> NDArray[np.float64]:
        raise TypeError("SpiralSearchPolicy runs whole episodes: use run_episode(env, obs, info)")

    def path(self, dt_s: float) -> tuple[NDArray[np.float64], str]:
        """Spiral offsets (T, 2) in m, one per control tick at constant path speed, and the
        reason it ends ("max_radius" or "timeout")."""
        b = self.pitch_m / (2 * np.pi)
        theta, points = 0.0, []
        for _ in range(max(1, round(self.timeout_s / dt_s))):
            radius = b * theta
            theta += self.speed_m_per_s * dt_s / np.hypot(radius, b)
            radius = b * theta
            if radius > self.max_radius_m:
                return np.array(points or [[0.0, 0.0]]), "max_radius"
            points.append((radius * np.cos(theta), radius * np.sin(theta)))
        return np.array(points), "timeout"

    def run_episode(self, env: Any, obs: NDArray[np.float32],
                    info: dict[str, Any]) -> dict[str, Any]:
        """Probe at the estimate, then spiral out; return the episode's final info."""
        _, _, terminated, truncated, info = env.step(np.zeros(2))
        if terminated or truncated:
            return info
        if not info["converged"]:
            return {**info, "failure": "unconverged"}
        unwrapped = env.unwrapped
        offsets, end = self.path(unwrapped.config.wrist.control_dt_s)
        _, _, terminated, truncated, info = unwrapped.slide(offsets)
        if terminated or truncated:
            return info
        return {**info, "failure": end}


# The contact filter and its ablation (issue 20): what each input buys, switched off in turn.
# The ramped policy's guard (results/CONTACT_FILTER.md): a divergence guard over a plausible
# set, half and ring steps, re-check restarts, the chosen move pulled back until safe, and 2 %
# of the plausible set allowed past the limit, loosening to 25 % as the probes run out.
_RAMPED = {"guard": True, "half_steps": True, "recheck": True, "shrink": True,
           "risk_plausible": 0.02, "risk_plausible_final": 0.25}
_CHORD = {**_RAMPED, "rocking": True, "whole_search": True, "chord_share": CHORD_SHARE,
          "reach_past_start": True}
_CALIBRATED = {**_CHORD, "calibrate_grasp": True, "spread": 1.5}
# The inputs switched off in turn: one wrench (the last probe's posterior, no pose); + pose
# (the contact height); + history (every probe of the episode); the full policy adds the
# active choice of the next probe (and with it the guard, which only the active choice has)
_INPUTS = {"one-wrench": {"use_history": False, "use_pose": False, "active": False},
           "pose": {"use_history": False, "use_pose": True, "active": False},
           "history": {"use_history": True, "use_pose": True, "active": False}}
CONTACT_FILTER_ABLATION = {
    **{f"contact-filter-{inputs}": off for inputs, off in _INPUTS.items()},
    "contact-filter": {},  # + the active choice of the next probe
    # + a divergence guard over a plausible set, half and ring steps, re-check restarts
    # (results/CONTACT_FILTER.md, "development set"): not clearly better, not the default
    "contact-filter-guarded": {"guard": True, "half_steps": True, "recheck": True},
    # + the chosen move checked on every particle and pulled back until safe, and a guard
    # allowing 2 % of the plausible set past the limit instead of 10 % (CONTACT_FILTER.md)
    "contact-filter-cautious": {"guard": True, "half_steps": True, "recheck": True,
                                "shrink": True, "risk_plausible": 0.02},
    # + the guard loosened as the probes run out: 2 % of the plausible set for the first
    # probes, rising to 25 % for the last (ContactFilter.guard_limit, CONTACT_FILTER.md)
    "contact-filter-ramped": _RAMPED,
    # + rocking probes among the candidates (the wrist turned 2° with the tip in place,
    # `episode.tilt_action`; results/CONTACT_FILTER.md, far starts): on a development set
    # within noise of the ramped policy, not the default
    "contact-filter-rocking": {**_RAMPED, "rocking": True},
    # + the whole history searched again after each probe, from a larger draw of the prior
    # (`ContactFilter._search_whole_history`: at a far start the first reading buries the
    # truth under its mirror; results/CONTACT_FILTER.md, "the whole-history search")
    "contact-filter-rescan": {**_RAMPED, "whole_search": True},
    "contact-filter-rocking-rescan": {**_RAMPED, "rocking": True, "whole_search": True},
    # + a crossing contact's support read anywhere on the chord between the rim's crossings
    # of the hole's edge, as a mixture with the point (`ContactFilter`'s `chord_share`;
    # results/CONTACT_FILTER.md, "the chord contact"), and a move to a hole more than 14 mm
    # from the start (after a re-grasp) kept where the posterior puts it within the limit
    "contact-filter-chord": _CHORD,
    # + the grasp calibrated across the episodes of a cell that does not re-grasp
    # (`contact_filter.calibration`), and the readings' spreads widened by half
    "contact-filter-calibrated": _CALIBRATED,
    # its ablation (configs/sweeps/contact-filter-calibrated-ablation.yaml): the same policy
    # with the inputs switched off in turn, the grasp's calibration across episodes kept
    **{f"contact-filter-calibrated-{inputs}": {**_CALIBRATED, **off}
       for inputs, off in _INPUTS.items()},
    # the calibrated policy with the readings' spreads doubled (measured, not better on
    # randomized: results/CONTACT_FILTER.md, "the readings read wider still")
    "contact-filter-wide": {**_CALIBRATED, "spread": 2.0},
}
POLICY_NAMES = ("lfd", "analytic", "gp-sign", "gp-regression", "gp-transient", "spiral", "rl",
                *CONTACT_FILTER_ABLATION, "oracle")
GP_POLICIES = {"gp-sign": GPSignPolicy, "gp-regression": GPRegressionPolicy,
               "gp-transient": GPTransientPolicy}


def make_policy(name: str, model: Any = None, config: PegInHoleConfig | None = None) -> Any:
    """Build a policy by its CLI name; the GP policies need a fitted model, `rl` an exported
    actor (`learners.models.rl_policy.load_policy`), `contact-filter` a
    `contact_filter.ContactFilterModel` (`pih fit-filter`; it reads the pose, so the env must run
    with `episode.observe_pose`, which `evaluate_policies` switches on for it). The analytic
    baseline takes the nominal peg and
    hole radii from `config` (default: the paper's): it knows the geometry, not the variant's
    errors."""
    from learners.models.rl_policy import MLPActor, RLPolicy

    if name == "rl":
        if not isinstance(model, MLPActor):
            raise ValueError("policy 'rl' needs a policy trained by pih train-rl: --model "
                             "RUN_FOLDER or its policy.npz")
        return RLPolicy(model)
    if isinstance(model, MLPActor) and name in GP_POLICIES:
        raise ValueError(f"policy {name!r} needs a GP model (pih train), not an RL policy")
    if name == "lfd":
        return LfDPolicy()
    if name == "spiral":
        return SpiralSearchPolicy()
    if name == "oracle":
        return OraclePolicy()
    if name == "analytic":
        g = (config or PegInHoleConfig()).geometry
        return AnalyticPolicy(g.peg_radius_m, g.hole_radius_m)
    if name in CONTACT_FILTER_ABLATION:
        from learners.policies.contact_filter import ContactFilterModel, ContactFilterPolicy

        if not isinstance(model, ContactFilterModel):
            raise ValueError(f"policy {name!r} needs a model fitted by pih fit-filter: "
                             "--model FILE.json")
        policy = ContactFilterPolicy(model, config or PegInHoleConfig(),
                                     **CONTACT_FILTER_ABLATION[name])
        policy.name = name
        return policy
    if name in GP_POLICIES:
        if model is None:
            raise ValueError(f"policy {name!r} needs a trained model (pih train)")
        return GP_POLICIES[name](model)
    raise ValueError(f"unknown policy {name!r}; expected one of {POLICY_NAMES}")
