"""`PegInHole-v0`: force-guided peg-in-hole insertion with a GAC probe as one step."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from .approach import DMPApproach, demonstration_path
from .config import PegInHoleConfig, build_config
from .physics import PegPhysics, SimulationUnstable
from .probe import Prober, ProbeResult
from .sensor import WrenchSensor

WRENCH_LABELS = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")


class PegInHoleEnv(gym.Env):
    """Peg-in-hole insertion under an inaccurate hole estimate, after Jha et al. (2022).

    A 20 mm peg hangs below a wrist force/torque sensor on a Cartesian compliant wrist
    (stiffness 10, 10, 2 N/mm; rotation held stiff). The hole (22 mm) sits at a true position;
    the robot only knows an estimate with error e ~ U[-r, r]^2. Each `step` is one contact probe:
    retract if in contact, move laterally by the action, then descend under the paper's
    generalized accommodation controller (GAC) until the wrench is quasi-steady or the peg drops in.

    ## Action space
    `Box(-a, a, (2,), float32)`, a = `episode.max_action_m` (default 0.01 m).

    | index | meaning | unit |
    |---|---|---|
    | 0 | lateral correction dx of the commanded position, relative to the current one | m |
    | 1 | lateral correction dy | m |

    The first step of a policy that trusts the estimate is (0, 0). Out-of-bounds actions are
    clipped (`info["action_clipped"]`); NaN/inf actions raise `ValueError`.

    ## Observation space
    The tared quasi-static wrench at the end of the probe (its mean over the last
    `probe.convergence_window_s`), in the sensor frame (axes aligned with the world; z up), as
    the environment's push on the peg, float32:

    | index | name | unit |
    |---|---|---|
    | 0-2 | Fx, Fy, Fz (Fz > 0 when the surface pushes the peg up) | N |
    | 3-5 | Mx, My, Mz about the sensor site on the peg axis | N·m |
    | 6-7 | (only with `episode.observe_correction`) accumulated correction x, y | m |
    | 8 | (only with `episode.observe_correction`) probe index | 1 |

    ## Rewards
    +1 on insertion; `episode.probe_cost` (default 0.01) subtracted for every probe.

    ## Starting state
    `reset` places the hole (nominal position (0, 0), or `options["hole_xy"]`), draws the error
    (or takes `options["offset"] = (dx, dy)` exactly) and puts the wrist at rest at its hover pose
    above the estimate (`probe.hover_height_m` above the top surface), out of contact. The sensor
    is tared there. Reset never probes; the returned observation is the free-space wrench.

    ## Episode end
    `terminated` on insertion (peg tip `episode.insertion_depth_m` below the top surface).
    `truncated` after `episode.max_probes` probes, when the commanded position is more than
    `episode.divergence_limit_m` from the true hole, or when MuJoCo reports an instability.

    ## Info
    | key | meaning | unit |
    |---|---|---|
    | offset | commanded peg position minus true hole position, x y (privileged) | m |
    | probes | probes done this episode | 1 |
    | inserted | peg inserted | bool |
    | converged | last probe reached a quasi-steady wrench | bool |
    | peak_force | largest contact force magnitude seen this episode | N |
    | sim_time | simulated time since reset | s |
    | failure | None, "max_probes", "diverged" or "unstable" | - |
    | action_clipped | the last action was outside the bounds and was clipped | bool |
    | hole_xy, estimate_xy | true hole position and the estimate the episode started from | m |

    ## Arguments
    `gym.make("PegInHole-v0", config=PATH_OR_DICT, render_mode=None, **overrides)`: any config
    key (see `configs/paper.yaml`) can be overridden by name (`gamma=0.4`) or with its section
    (`gac__gamma=0.4`); an impossible configuration raises `ConfigError` naming the key.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(self, config: str | Path | dict[str, Any] | PegInHoleConfig | None = None,
                 render_mode: str | None = None, **overrides: Any) -> None:
        self.config = build_config(config, **overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, "
                             f"got {render_mode!r}")
        self.render_mode = render_mode
        c = self.config
        self.physics = PegPhysics(c)
        self.sensor = WrenchSensor(c.sensor.force_noise_std_n, c.sensor.torque_noise_std_nm,
                                   c.sensor.lowpass_cutoff_hz, c.wrist.control_dt_s)
        self.prober = Prober(c, self.physics, self.sensor)
        bound = np.float32(c.episode.max_action_m)
        self.action_space = spaces.Box(-bound, bound, shape=(2,), dtype=np.float32)
        obs_dim = 9 if c.episode.observe_correction else 6
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float32)
        self.hover_z = c.geometry.peg_length_m + c.probe.hover_height_m  # flange height, m
        self.approach = (DMPApproach.from_file(demonstration_path(c.approach.demonstration))
                         if c.approach.mode == "dmp" else None)
        self._renderer: Any = None
        self._reset_episode_state(np.zeros(2), np.zeros(2))

    # -- Gymnasium API -------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = dict(options or {})
        hole_xy = _xy_option(options.pop("hole_xy", (0.0, 0.0)), "hole_xy")
        if "offset" in options:
            offset = _xy_option(options.pop("offset"), "offset")
        else:
            r = self.config.episode.offset_range_m
            offset = self.np_random.uniform(-r, r, size=2)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; "
                             "expected 'offset' and/or 'hole_xy'")
        estimate = hole_xy + offset
        self._reset_episode_state(hole_xy, estimate)
        try:
            self._approach(hole_xy, self._hover_pose(estimate))
        except SimulationUnstable as exc:  # reset cannot end an episode: refuse clearly
            raise SimulationUnstable(f"the approach at reset is unstable with this "
                                     f"configuration ({exc}); check stiffness, inertia and "
                                     "timestep settings") from None
        self.sensor.tare(self.physics.raw_wrench())
        self._approach_time = self.physics.time_s
        self._last_obs = self._observe(self.prober.read(self.np_random))
        if self.render_mode == "human":
            self.render()
        return self._last_obs, self._info()

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self._done:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        correction = self._validate_action(action)
        reward = 0.0
        try:
            self._retract_if_in_contact()
            self._move_laterally(correction)
            if self._diverged():
                self._failure = "diverged"
            else:
                result = self.prober.probe(self.np_random)
                self._record_probe(result)
                reward -= self.config.episode.probe_cost
                if result.inserted:
                    reward += 1.0
                elif self._probes >= self.config.episode.max_probes:
                    self._failure = "max_probes"
        except SimulationUnstable as exc:
            self._failure = "unstable"
            self._unstable_reason = str(exc)
        terminated = self._inserted
        truncated = self._failure is not None
        self._done = terminated or truncated
        if self.render_mode == "human":
            self.render()
        return self._last_obs, reward, terminated, truncated, self._info()

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode to make()")
            return None
        if self._renderer is None:
            from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

            camera = {"distance": 0.2, "elevation": -25.0, "azimuth": 135.0,
                      "lookat": np.array([*self._hole_xy, 0.0])}
            self._renderer = MujocoRenderer(self.physics.model, self.physics.data,
                                            default_cam_config=camera, width=640, height=480)
        return self._renderer.render(self.render_mode)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- the story of one step -----------------------------------------------------------------

    def _approach(self, hole_xy: NDArray[np.float64], hover: NDArray[np.float64]) -> None:
        """Bring the wrist to rest at the hover pose: along the DMP rollout from the start pose,
        or (mode "hover") placed there directly. The sensor is not tared yet, so the approach
        reads raw-minus-previous-bias; its peak force is judged from contacts instead."""
        if self.approach is None:
            self.physics.reset(hole_xy, hover)
            self.prober.commanded = hover.copy()
            for _ in range(3):  # let the actuators take up the (compensated) load
                self.physics.tick()
            return
        a = self.config.approach
        start = np.array(a.start_xyz_m) + self.np_random.uniform(
            -a.start_jitter_m, a.start_jitter_m, size=3)
        start_pose = np.r_[start, 0.0, 0.0, 0.0]
        self.physics.reset(hole_xy, start_pose)
        self.prober.commanded = start_pose
        path = self.approach.trajectory(start, hover[:3], self.config.wrist.control_dt_s,
                                        a.duration_s)
        self._approach_contacts = self.prober.follow(path)
        self.prober.move_to(hover, self.np_random)

    def _validate_action(self, action: Any) -> NDArray[np.float64]:
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (2,):
            raise ValueError(f"action must have 2 entries (dx, dy) in metres, got shape "
                             f"{np.shape(action)}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a}")
        bound = self.config.episode.max_action_m
        clipped = np.clip(a, -bound, bound)
        self._action_clipped = bool(np.any(clipped != a))
        return clipped

    def _retract_if_in_contact(self) -> None:
        if self.physics.peg_contacts() > 0 or self.physics.peg_tip_z() < self.hover_z - 1e-4:
            target = self.prober.commanded.copy()
            target[2] = self.hover_z
            self._peak_force = max(self._peak_force, self.prober.move_to(target, self.np_random))

    def _move_laterally(self, correction: NDArray[np.float64]) -> None:
        self._correction += correction
        if np.any(correction != 0):
            target = self.prober.commanded.copy()
            target[:2] += correction
            self._peak_force = max(self._peak_force, self.prober.move_to(target, self.np_random))

    def _diverged(self) -> bool:
        offset = self.prober.commanded[:2] - self._hole_xy
        return bool(np.linalg.norm(offset) > self.config.episode.divergence_limit_m)

    def _record_probe(self, result: ProbeResult) -> None:
        self._probes += 1
        self._converged = result.converged
        self._inserted = result.inserted
        self._peak_force = max(self._peak_force, result.peak_force_n)
        self._last_obs = self._observe(result.wrench)

    # -- helpers -------------------------------------------------------------------------------

    def _reset_episode_state(self, hole_xy: NDArray[np.float64],
                             estimate_xy: NDArray[np.float64]) -> None:
        self._hole_xy = np.array(hole_xy, dtype=float)
        self._estimate_xy = np.array(estimate_xy, dtype=float)
        self._correction = np.zeros(2)
        self._probes = 0
        self._converged = False
        self._inserted = False
        self._peak_force = 0.0
        self._failure: str | None = None
        self._unstable_reason = ""
        self._action_clipped = False
        self._approach_time = 0.0
        self._approach_contacts = 0
        self._done = False
        self._last_obs = np.zeros(self.observation_space.shape, dtype=np.float32)

    def _hover_pose(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array([xy[0], xy[1], self.hover_z, 0.0, 0.0, 0.0])

    def _observe(self, wrench: NDArray[np.float64]) -> NDArray[np.float32]:
        if not np.all(np.isfinite(wrench)):  # never hand a NaN to the agent
            self._failure = "unstable"
            return self._last_obs
        if self.config.episode.observe_correction:
            wrench = np.concatenate([wrench, self._correction, [self._probes]])
        return wrench.astype(np.float32)

    def _info(self) -> dict[str, Any]:
        info: dict[str, Any] = {
            "offset": self.prober.commanded[:2] - self._hole_xy,
            "probes": self._probes,
            "inserted": self._inserted,
            "converged": self._converged,
            "peak_force": self._peak_force,
            "sim_time": self.physics.time_s,
            "failure": self._failure,
            "action_clipped": self._action_clipped,
            "hole_xy": self._hole_xy.copy(),
            "estimate_xy": self._estimate_xy.copy(),
            "approach_time": self._approach_time,
            "approach_contacts": self._approach_contacts,
        }
        if self._unstable_reason:
            info["unstable_reason"] = self._unstable_reason
        return info


def _xy_option(value: Any, name: str) -> NDArray[np.float64]:
    xy = np.asarray(value, dtype=float).reshape(-1)
    if xy.shape != (2,) or not np.all(np.isfinite(xy)):
        raise ValueError(f"reset option {name!r} must be two finite numbers in metres, "
                         f"got {value!r}")
    return xy
