"""`PegInHole-v0`: force-guided peg-in-hole insertion with a GAC probe as one step."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from .approach import DMPApproach, demonstration_path
from .config import PegInHoleConfig, build_config
from .embodiment import make_physics
from .physics import SimulationUnstable
from .probe import Prober, ProbeResult
from .rendering import SceneRenderer, require_display
from .scene import grasp_pose, tilt_flange_shift, tilt_quat, tilt_vector
from .sensor import WRENCH_LABELS as WRENCH_LABELS  # re-exported: its old home
from .sensor import WrenchSensor

# Failures that are terminal states of the task (the paper declares failure there), as opposed
# to limits of an episode or of the simulator, which truncate it.
TERMINAL_FAILURES = ("diverged", "off_surface")
# Where an episode's simulated time after the approach goes (`info["time_split_s"]`, s).
TIME_SPLIT = ("retract", "lateral", "descent", "contact", "insertion")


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

    With `episode.tilt_action` (issue 20; the Cartesian wrist only) the action is
    `Box((-a, -a, -t, -t), (a, a, t, t), (4,))`, t = `episode.max_tilt_rad` (default 0.05 rad),
    and indices 2-3 are the wrist's tilt (rx, ry; rad, hinge_x then hinge_y) for this probe,
    absolute, not added to the last: before descending, the flange turns to it about the
    nominal tip (the tool point, `geometry.peg_length_m` below the flange), so the tool point
    moves by (dx, dy) only and the flange sits `L sin ry, -L cos ry sin rx` off it. Why: a
    rocking probe puts the face's lowest edge point where the robot chooses, so whether it drops
    over the hole tells the hole's side (results/CONTACT_FILTER.md, far starts). A tilted peg
    meets the plate at its lowest edge point; the wrench is read in the turned sensor frame, and
    `info["offset"]` and the divergence check follow the tool point. (0, 0) is the level probe
    of the 2-entry action, bit for bit.

    ## Observation space
    The tared wrench at the end of the probe, in the sensor frame (axes aligned with the world;
    z up), as the environment's push on the peg, float32. What "the end" means is the probe's
    stop rule (`probe.stop_rule`): `"converged"` (default, the paper's quasi-static probe) reports
    the mean over the last `probe.convergence_window_s` once the wrench has settled;
    `"contact_time"` ends the probe `probe.contact_time_s` after first contact (|Fz| above
    `probe.min_contact_force_n`, or 5 noise standard deviations if larger) and reports the mean
    over the last `probe.contact_window_s`, before the GAC has converged. A sensor with its own
    output rate (`sensor.sample_rate_hz`, e.g. the `ft300` preset's 100 Hz) is read every
    control tick as its last sample, held (`peg_env.sensor`).

    | index | name | unit |
    |---|---|---|
    | 0-2 | Fx, Fy, Fz (Fz > 0 when the surface pushes the peg up) | N |
    | 3-5 | Mx, My, Mz about the sensor site on the peg axis | N·m |
    | 6 … 5+6S | (only with `episode.observe_transient`) transient summary, see below | N, N·m |
    | next 2 | (only with `episode.observe_correction`) accumulated correction x, y | m |
    | next | (only with `episode.observe_correction`) probe index | 1 |
    | last 6 | (only with `episode.observe_pose`) flange x, y, z commanded, then measured | m |

    The transient summary: for each of S = `probe.transient_segments` equal stretches from
    first contact to the probe's end, oldest first, the mean Fx, Fy, Fz (N), Mx, My, Mz (N·m);
    zeros if the probe never touched.

    The pose (`episode.observe_pose`, world frame, m): the robot's own flange position when
    the wrench was read (the probe's end; at `reset`, the hover pose). Commanded is the
    stiffness controller's set point, measured the wrist's actual position; their difference
    is the wrist's deflection under the contact force (about Fz / 2 N/mm = 2.5 mm on z at a
    converged probe). The measured z of a converged probe is the contact height plus the
    peg's length, so probes at several places map the surface under the peg.

    ## Rewards
    +1 on insertion; `episode.probe_cost` (default 0.01) subtracted for every probe, and on a
    terminal failure (diverged, past the plate) for every probe left in `episode.max_probes`
    too (`episode.charge_unused_probes`), so a failed episode always costs the whole budget.

    ## Starting state
    `reset` places the hole (nominal position (0, 0), or `options["hole_xy"]`), draws the error
    (or takes `options["offset"] = (dx, dy)` exactly) and puts the wrist at rest at its hover pose
    above the estimate (`probe.hover_height_m` above the top surface), out of contact. Errors and
    offsets are measured from the *taught* wrist pose: the one at which the peg, as the
    configuration holds it, sits centred over the hole (the pose a demonstration records). With
    a centred grasp it is the hole's position; a fixed grasp error (`geometry.grasp_offset_m`,
    `geometry.grasp_tilt_rad`, a calibration error) moves it by the tip's lateral shift, while a
    per-episode re-grasp (`variation.grasp_*`) does not: it is unknown to the robot. The sensor
    is tared there. Reset never probes; the returned observation is the free-space wrench.

    ## Episode end
    Gymnasium's terminated means a terminal state of the task (the MDP), good or bad; truncated
    means the episode was cut short for a reason outside the task's dynamics.
    - `terminated` on insertion: the peg tip `episode.insertion_depth_m` below the top surface
      with its axis in the bore (within the radial clearance of the hole's axis, plus 0.1 mm of
      admitted contact penetration).
    - `terminated`, `failure="diverged"`: the commanded position is more than
      `episode.divergence_limit_m` from the taught pose (the paper declares failure there). Checked
      after the lateral move, before probing: such a step does not probe.
    - `terminated`, `failure="off_surface"`: the tip passed the insertion depth outside the
      bore (the peg went past the plate's edge; only possible with a large divergence limit).
    - `truncated`, `failure="max_probes"`: `episode.max_probes` probes without insertion (a
      budget, not a state of the task).
    - `truncated`, `failure="unstable"`: MuJoCo reported an instability (bad qacc/qpos/qvel, full
      contact or constraint buffer) or a non-finite state; the observation stays the last
      finite one and `info["unstable_reason"]` says what happened.

    ## Info
    | key | meaning | unit |
    |---|---|---|
    | offset | commanded wrist position minus the taught pose, x y (privileged) | m |
    | tip_offset | peg tip (this episode's grasp) over the hole's top centre, x y (privileged) | m |
    | probes | probes (and slides) done this episode | 1 |
    | inserted | peg inserted | bool |
    | converged | last probe reached a quasi-steady wrench | bool |
    | peak_force | largest contact force magnitude seen this episode | N |
    | sim_time | simulated time since reset | s |
    | failure | None, "diverged", "off_surface", "max_probes" or "unstable" | - |
    | action_clipped | the last action was outside the bounds and was clipped | bool |
    | hole_xy, estimate_xy | true hole position and the estimate the episode started from | m |
    | approach_time | simulated time the approach at reset took (DMP, or 3 ticks in "hover") | s |
    | approach_contacts | control ticks of the approach with the peg in contact (0 when clean) | 1 |
    | variant | this episode's task variant (`variant_params()`: tilts, grasp, friction) | in keys |
    | unstable_reason | (only after an instability) MuJoCo's warning names and the time | - |
    | probe_stop | what ended the last probe (below) | - |
    | time_split_s | simulated time since the approach, split as `TIME_SPLIT` (below) | s |

    `probe_stop`: converged, contact_time, inserted, off_surface or timeout (slides: path_end
    or diverged). `time_split_s`: retract, lateral moves, descent to first contact, contact
    (probes that did not insert, and slides), insertion (the probe that ended in the bore).

    ## Continuous motion
    `env.unwrapped.slide(lateral_offsets_m)` runs a lateral path under the GAC without
    retracting (spiral search uses it); see its docstring.

    ## Rendering
    `render_mode` is None, "rgb_array", "rgb_array_list" or "human"; the camera frames the
    contact from the side where the plate is drawn cut away (its near half ghosted, so the bore
    and the peg in it show); the F/T sensor and the flange are drawn above the peg; the tared
    wrench is drawn as two arrows, the force (red, 4 mm/N) ending at the peg tip and the moment
    (blue, 1 m/(N·m)) at the sensor site (`peg_env.rendering`). Drawing changes no number of
    the simulation (it draws a copy of the state; tests/test_rendering.py).
    - "rgb_array": `render()` draws the current state, one (480, 640, 3) uint8 image.
    - "rgb_array_list": frames are drawn *during* every motion, one per 1/`render_fps` s of
      simulated time (approach, retract, moves, probes, slides), plus one at the end of reset;
      `render()` returns those drawn since the last `render()` or `reset` and forgets them
      (their simulated times, s, are then in `env.unwrapped.frame_times_s`). A
      video of the motion is Gymnasium's `save_video(env.render(), folder,
      fps=env.metadata["render_fps"])` at the end of an episode (`pih evaluate --video`).
      Gymnasium's `RecordVideo` wrapper (1.x) keeps one frame per step even from this mode
      (its `_capture_frame` records the last frame of the list), so with it a probe is one
      frame.
    - "human": a window (GLFW), drawn during motions as above. Without a display it raises
      `RenderUnavailable` (naming "rgb_array" and MUJOCO_GL=egl) before GLFW is touched, since
      GLFW would abort the process; `check_env` opens every declared mode, so on a headless
      machine pass it `skip_render_check=True`.

    ## Arguments
    `gym.make("PegInHole-v0", config=PATH_OR_DICT, render_mode=None, **overrides)`: any config
    key (see `configs/paper.yaml`) can be overridden by name (`gamma=0.4`) or with its section
    (`gac__gamma=0.4`); an impossible configuration raises `ConfigError` naming the key.
    `embodiment="panda"` (or `config="panda"`) carries sensor and peg on a Franka Panda under
    joint impedance instead of the Cartesian wrist (needs the `[arm]` extra; `peg_env.arm`);
    spaces, rewards, episode end and info are the same, and positions stay in the same world
    frame (the nominal hole's top centre at the origin, the arm's base at
    `wrist.arm_base_xyz_m`).
    """

    metadata = {"render_modes": ["human", "rgb_array", "rgb_array_list"], "render_fps": 30}

    def __init__(self, config: str | Path | dict[str, Any] | PegInHoleConfig | None = None,
                 render_mode: str | None = None, **overrides: Any) -> None:
        self.config = build_config(config, **overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, "
                             f"got {render_mode!r}")
        if render_mode == "human":
            require_display()  # before GLFW is touched: without a display it aborts the process
        self.render_mode = render_mode
        c = self.config
        self.physics = make_physics(c)
        self.sensor = WrenchSensor.from_config(c.sensor, c.wrist.control_dt_s)
        self.prober = Prober(c, self.physics, self.sensor)
        self.prober.pose_error_xy = np.zeros(2)  # the robot's repeatability error (m)
        self._variant: dict[str, float] = {}
        self._tip_shift = np.zeros(2)  # this episode's grasp: tip minus flange, x y (m)
        self._apply_variant(draw=False)  # the fixed variant (geometry keys), until reset
        # The fixed grasp's tip shift: the taught pose is the hole's position less this.
        self._taught_shift = self._tip_shift.copy()
        bound = np.float32(c.episode.max_action_m)
        if c.episode.tilt_action:
            high = np.array([bound, bound, c.episode.max_tilt_rad, c.episode.max_tilt_rad],
                            dtype=np.float32)
            self.action_space = spaces.Box(-high, high, dtype=np.float32)
        else:
            self.action_space = spaces.Box(-bound, bound, shape=(2,), dtype=np.float32)
        obs_dim = (6 + 6 * c.probe.transient_segments * c.episode.observe_transient
                   + 3 * c.episode.observe_correction + 6 * c.episode.observe_pose)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float32)
        self.hover_z = c.geometry.peg_length_m + c.probe.hover_height_m  # flange height, m
        self.approach = (DMPApproach.from_file(demonstration_path(c.approach.demonstration))
                         if c.approach.mode == "dmp" else None)
        self._renderer: SceneRenderer | None = None
        self._frames: list[NDArray[np.uint8]] = []  # rgb_array_list: drawn since render()
        self._frame_times: list[float] = []  # their simulated times since reset (s)
        self.frame_times_s: list[float] = []  # those of the frames the last render() returned
        self._next_frame_s = 0.0  # simulated time of the next frame during a motion (s)
        self._tick_wrench: NDArray[np.float64] | None = None  # the latest reading (N, N·m)
        if render_mode in ("human", "rgb_array_list"):
            self.prober.on_tick = self._on_tick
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
        estimate = hole_xy - self._taught_shift + offset
        self._reset_episode_state(hole_xy, estimate)
        self._apply_variant(draw=True)
        self.prober.pose_error_xy = np.zeros(2)
        self._frames, self._frame_times, self._next_frame_s = [], [], 0.0
        self._tick_wrench = None
        try:
            self._approach(hole_xy, self._hover_pose(estimate))
        except SimulationUnstable as exc:  # reset cannot end an episode: refuse clearly
            raise SimulationUnstable(f"the approach at reset is unstable with this "
                                     f"configuration ({exc}); check stiffness, inertia and "
                                     "timestep settings") from None
        self.sensor.tare(self.physics.raw_wrench(), self.physics.time_s)
        self._approach_time = self.physics.time_s
        self._last_obs = self._observe(self.prober.read(self.np_random))
        if self.render_mode in ("human", "rgb_array_list"):
            self._draw(self._last_obs[:6].astype(float))  # the state the agent starts from
        return self._last_obs.copy(), self._info()

    def variant_params(self) -> dict[str, float]:
        """This episode's task variant (drawn at `reset`, or the fixed configuration), as a
        flat dict of floats with units in the names: the hole's tilt and its direction, the
        grasp's offset and tilt, friction and the wrist's rotational stiffness."""
        return dict(self._variant)

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        self._require_running("step")
        action = self._validate_action(action)
        correction, tilt = action[:2], (action[2:] if self.config.episode.tilt_action else None)

        def one_probe() -> ProbeResult | None:
            self._retract_if_in_contact()
            self._move_laterally(correction, tilt)
            return None if self._diverged() else self.prober.probe(self.np_random)

        return self._run_motion(one_probe)

    def slide(self, lateral_offsets_m: Any, lateral_hold_depth_m: float | None = None
              ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Continuous lateral motion under the GAC, for search policies (spiral search).

        `lateral_offsets_m` (T, 2) is the commanded x, y, relative to the current commanded
        position, one row per control tick (`wrist.control_rate_hz`). Unlike `step` nothing
        retracts: a peg left resting on the surface by the last probe slides on it, the GAC
        still holding the contact force (the path's increments are Eq. (1)'s lateral
        reference increments), and a peg in free space descends as it moves. Once the tip is
        `lateral_hold_depth_m` (default: a quarter of `episode.insertion_depth_m`) below the
        surface the lateral motion stops and the descent finishes. Ends on insertion, on
        divergence, past the plate's edge, or when the path runs out. Counts as one probe;
        returns what `step` returns, the observation being the last (not quasi-static) wrench.
        """
        self._require_running("slide")
        path = np.asarray(lateral_offsets_m, dtype=float)
        if path.ndim != 2 or path.shape[1] != 2 or len(path) == 0:
            raise ValueError(f"lateral_offsets_m must have shape (T, 2) with T >= 1 (metres), "
                             f"got shape {np.shape(lateral_offsets_m)}")
        if not np.all(np.isfinite(path)):
            raise ValueError("lateral_offsets_m must be finite")
        hold = (0.25 * self.config.episode.insertion_depth_m if lateral_hold_depth_m is None
                else float(lateral_hold_depth_m))
        if not 0 < hold <= self.config.episode.insertion_depth_m:
            raise ValueError(f"lateral_hold_depth_m must lie in (0, insertion_depth_m = "
                             f"{self.config.episode.insertion_depth_m}] m, got {hold}")

        def one_slide() -> ProbeResult:
            before = self.prober.commanded[:2].copy()
            result = self.prober.slide(self.np_random, path, hold)
            self._correction += self.prober.commanded[:2] - before
            return result

        return self._run_motion(one_slide)

    def render(self) -> NDArray[np.uint8] | list[NDArray[np.uint8]] | None:
        """"rgb_array": the current state (H, W, 3); "rgb_array_list": the frames drawn since
        the last `render` or `reset` (see Rendering in the class docstring), then forgotten;
        "human": draw the current state in the window."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode to make()")
            return None
        if self.render_mode == "rgb_array_list":
            frames, self._frames = self._frames, []
            self.frame_times_s, self._frame_times = self._frame_times, []
            return frames
        return self._scene().frame(self._last_obs[:6].astype(float))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- drawing: frames during motions (rgb_array_list, human) -------------------------------

    def _scene(self) -> SceneRenderer:
        if self._renderer is None:
            self._renderer = SceneRenderer(self.physics, self.render_mode or "rgb_array")
        return self._renderer

    def _on_tick(self, wrench: NDArray[np.float64] | None) -> None:
        """After each control tick of a motion: draw a frame once the simulated time has
        reached the next multiple of 1/render_fps (reads the state, never changes it)."""
        if wrench is not None:
            self._tick_wrench = wrench
        fps = self.metadata["render_fps"]
        if self.physics.time_s + 1e-9 >= self._next_frame_s:
            self._draw(self._tick_wrench)
            self._next_frame_s = (np.floor(self.physics.time_s * fps + 1e-6) + 1) / fps

    def _draw(self, wrench: NDArray[np.float64] | None) -> None:
        frame = self._scene().frame(wrench)
        if self.render_mode == "rgb_array_list" and frame is not None:
            self._frames.append(frame)
            self._frame_times.append(self.physics.time_s)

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
        e = self.config.episode
        size, what = ((4, "(dx, dy) in metres, (rx, ry) in radians") if e.tilt_action
                      else (2, "(dx, dy) in metres"))
        try:
            a = np.asarray(action, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"action must be {size} numbers {what}, got {action!r}") from None
        if a.shape != (size,):
            raise ValueError(f"action must have {size} entries {what}, got shape "
                             f"{np.shape(action)}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a}")
        bound = e.max_action_m
        if e.tilt_action:
            bound = np.array([bound, bound, e.max_tilt_rad, e.max_tilt_rad])
        clipped = np.clip(a, -bound, bound)
        self._action_clipped = bool(np.any(clipped != a))
        return clipped

    def _retract_if_in_contact(self) -> None:
        """Back up to the hover height if a probe left the peg down (in contact, or the
        command below the hover pose); a peg already hovering does not move or dwell."""
        if self.physics.peg_contacts() > 0 or self.prober.commanded[2] < self.hover_z - 1e-6:
            target = self.prober.commanded.copy()
            target[2] = self.hover_z
            self._timed_move(target, "retract")

    def _move_laterally(self, correction: NDArray[np.float64],
                        tilt: NDArray[np.float64] | None = None) -> None:
        """Move the tool point by `correction` (m); with `tilt` (rad, `episode.tilt_action`)
        also turn the flange to it about the nominal tip, one motion."""
        self._correction += correction
        target = self.prober.commanded.copy()
        target[:2] += correction
        if tilt is not None:
            length = self.config.geometry.peg_length_m
            target[:2] += tilt_flange_shift(tilt, length) - tilt_flange_shift(target[3:5], length)
            target[3:5] = tilt
        if np.any(correction != 0) or np.any(target != self.prober.commanded):
            self._timed_move(target, "lateral")

    def _timed_move(self, target: NDArray[np.float64], phase: str) -> None:
        start = self.physics.time_s
        self._peak_force = max(self._peak_force, self.prober.move_to(target, self.np_random))
        self._time_split[TIME_SPLIT.index(phase)] += self.physics.time_s - start

    def _diverged(self) -> bool:
        return bool(np.linalg.norm(self._offset()) > self.config.episode.divergence_limit_m)

    def _offset(self) -> NDArray[np.float64]:
        """Commanded tool point minus the taught pose, x y (m)."""
        return self._commanded_tool_xy() - (self._hole_xy - self._taught_shift)

    def _commanded_tool_xy(self) -> NDArray[np.float64]:
        """The commanded tool point (the nominal tip), x y (m): the commanded flange, less the
        shift its commanded tilt puts it at (`episode.tilt_action`; without it, the flange)."""
        commanded = self.prober.commanded
        if not self.config.episode.tilt_action:
            return commanded[:2]
        return commanded[:2] - tilt_flange_shift(commanded[3:5],
                                                 self.config.geometry.peg_length_m)

    def _run_motion(self, motion: Callable[[], ProbeResult | None]
                    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Run one probe or slide (None: it never started, the peg had diverged) and judge the
        episode: terminated on a terminal state of the task (inserted, or failed: diverged,
        past the plate), truncated on a limit (max_probes) or a broken simulation."""
        reward = 0.0
        try:
            result = motion()
            if result is None or result.diverged:
                self._failure = "diverged"
            if result is not None:
                self._record_probe(result)
                reward += (1.0 if result.inserted else 0.0) - self.config.episode.probe_cost
                if result.off_surface:
                    self._failure = "off_surface"
                elif self._failure is None and not result.inserted \
                        and self._probes >= self.config.episode.max_probes:
                    self._failure = "max_probes"
        except SimulationUnstable as exc:
            self._failure = "unstable"
            self._unstable_reason = str(exc)
        terminated = self._inserted or self._failure in TERMINAL_FAILURES
        truncated = not terminated and self._failure is not None
        episode = self.config.episode
        if terminated and not self._inserted and episode.charge_unused_probes:
            # Without this charge a policy that cannot yet insert earns most by diverging at
            # once (0 > -max_probes·cost), which is where PPO converged in issue 13's runs.
            reward -= episode.probe_cost * max(0, episode.max_probes - self._probes)
        self._done = terminated or truncated
        if self.render_mode == "human":
            self.render()
        elif self.render_mode == "rgb_array_list" and not self._frames:
            self._draw(self._last_obs[:6].astype(float))  # a step too short for a frame
        return self._last_obs.copy(), reward, terminated, truncated, self._info()

    def _require_running(self, method: str) -> None:
        if self._done:
            raise RuntimeError(f"{method}() called on a finished episode; call reset() first")

    def _record_probe(self, result: ProbeResult) -> None:
        self._probes += 1
        self._converged = result.converged
        self._inserted = result.inserted
        self._probe_stop = result.stop
        self._peak_force = max(self._peak_force, result.peak_force_n)
        if result.transient is not None:
            self._transient = result.transient
        self._last_obs = self._observe(result.wrench)
        if result.inserted:  # the final descent, from the hover pose into the bore
            self._time_split[TIME_SPLIT.index("insertion")] += result.duration_s
        else:
            free = (result.contact_start_s if np.isfinite(result.contact_start_s)
                    else result.duration_s)
            self._time_split[TIME_SPLIT.index("descent")] += free
            self._time_split[TIME_SPLIT.index("contact")] += result.duration_s - free

    # -- helpers -------------------------------------------------------------------------------

    def _apply_variant(self, draw: bool) -> None:
        """Set this episode's task variant on the compiled model: the fixed values of the
        `geometry`/`wrist` keys plus, with `draw`, the `variation` draws from `np_random`.
        Each draw happens only when its range is on, always in the same order, after the
        offset's draw and before the approach (which must meet the tilted hole and the
        re-grasped peg): with every variation off the random stream is untouched."""
        c, v = self.config, self.config.variation
        rng = self.np_random if draw else None  # (the property would seed itself)
        hole_tilt = tilt_vector(c.geometry.hole_tilt_rad, c.geometry.hole_tilt_direction_rad)
        grasp_offset = np.array(c.geometry.grasp_offset_m, dtype=float)
        grasp_tilt = tilt_vector(c.geometry.grasp_tilt_rad, c.geometry.grasp_tilt_direction_rad)
        friction, stiffness = None, None
        if draw:
            for vector, bound in ((hole_tilt, v.hole_tilt_max_rad),
                                  (grasp_offset, v.grasp_offset_max_m),
                                  (grasp_tilt, v.grasp_tilt_max_rad)):
                if bound > 0:
                    vector += tilt_vector(rng.uniform(0.0, bound), rng.uniform(0.0, 2 * np.pi))
            if v.friction_range[1] > 0:
                friction = float(rng.uniform(*v.friction_range))
            lo, hi = v.rotational_stiffness_range_nm_per_rad
            if hi > 0:
                stiffness = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
        grasp_on = bool(np.any(grasp_offset != 0) or np.any(grasp_tilt != 0))
        grasp = grasp_pose(c, grasp_offset, grasp_tilt) if grasp_on else None
        # The tip's lateral position relative to the flange, wrist unrotated.
        self._tip_shift = np.zeros(2) if grasp is None else grasp[2][:2].copy()
        self.physics.apply_variant(
            hole_quat=tilt_quat(hole_tilt) if np.any(hole_tilt != 0) else None,
            grasp=grasp,
            friction=friction, rotational_stiffness_nm_per_rad=stiffness)

        def polar(vector: NDArray[np.float64]) -> tuple[float, float]:
            return float(np.hypot(*vector)), float(np.arctan2(vector[1], vector[0]))

        (tilt, tilt_dir), (gtilt, gtilt_dir) = polar(hole_tilt), polar(grasp_tilt)
        self._variant = {
            "hole_tilt_rad": tilt, "hole_tilt_direction_rad": tilt_dir,
            "grasp_offset_x_m": float(grasp_offset[0]), "grasp_offset_y_m": float(grasp_offset[1]),
            "grasp_tilt_rad": gtilt, "grasp_tilt_direction_rad": gtilt_dir,
            "friction": c.geometry.friction if friction is None else friction,
            "rotational_stiffness_nm_per_rad": (c.wrist.rotational_stiffness_nm_per_rad
                                                if stiffness is None else stiffness),
        }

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
        self._transient = np.zeros(6 * self.config.probe.transient_segments)
        self._probe_stop = ""
        self._time_split = np.zeros(len(TIME_SPLIT))

    def _hover_pose(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array([xy[0], xy[1], self.hover_z, 0.0, 0.0, 0.0])

    def _observe(self, wrench: NDArray[np.float64]) -> NDArray[np.float32]:
        if not (np.all(np.isfinite(wrench)) and np.all(np.isfinite(self._transient))):
            self._failure = "unstable"  # never hand a NaN to the agent
            return self._last_obs
        parts = [wrench]
        if self.config.episode.observe_transient:
            parts.append(self._transient)
        if self.config.episode.observe_correction:
            parts += [self._correction, [self._probes]]
        if self.config.episode.observe_pose:
            parts += [self.prober.commanded[:3], self.physics.flange_pose()[:3]]
        return np.concatenate(parts).astype(np.float32)

    def _info(self) -> dict[str, Any]:
        info: dict[str, Any] = {
            "offset": self._offset(),
            "tip_offset": self._commanded_tool_xy() + self._tip_shift - self._hole_xy,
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
            "variant": self.variant_params(),
            "probe_stop": self._probe_stop,
            "time_split_s": self._time_split.copy(),
        }
        if self._unstable_reason:
            info["unstable_reason"] = self._unstable_reason
        return info


def _xy_option(value: Any, name: str) -> NDArray[np.float64]:
    message = f"reset option {name!r} must be two finite numbers in metres, got {value!r}"
    try:
        xy = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(message) from None
    if xy.shape != (2,) or not np.all(np.isfinite(xy)):
        raise ValueError(message)
    return xy
