"""The MuJoCo side of the simulation: model, stepping in blocks, raw readings, instability.

Everything that touches `mujoco` lives here (plus rendering in the env), so the task logic in
`probe.py` and `env.py` reads as control code. One `tick()` is one 280 Hz control period of
`substeps` physics steps, stepped in C with `nstep` (no Python in the inner loop).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from .config import PegInHoleConfig
from .scene import FT_SITE, HOLE_BODY, JOINTS, PEG_BODY, PEG_GEOM, build_mjcf, rotational_gains

# Warnings that mean the integration went wrong, not just that a buffer was large.
_INSTABILITY_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_CONTACTFULL,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
)


class SimulationUnstable(RuntimeError):
    """MuJoCo raised an instability warning or produced a non-finite state."""


class PegPhysics:
    """Compiled scene plus the few state accessors the probe needs (SI units, world frame)."""

    def __init__(self, config: PegInHoleConfig) -> None:
        self._compile(config, build_mjcf(config))
        m = self.model
        self._qpos_adr = np.array([m.jnt_qposadr[mujoco.mj_name2id(
            m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in JOINTS])
        self._rot_actuators = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, j)
                                        for j in JOINTS[3:]])
        self._base["gainprm"] = m.actuator_gainprm[self._rot_actuators].copy()
        self._base["biasprm"] = m.actuator_biasprm[self._rot_actuators].copy()

    def _compile(self, config: PegInHoleConfig, mjcf: str) -> None:
        """Compile `mjcf` and look up what every embodiment shares: the hole, the peg, the F/T
        site and sensors, the instability counters and the nominal values of the variants."""
        self.config = config
        self.model = mujoco.MjModel.from_xml_string(mjcf)
        self.data = mujoco.MjData(self.model)
        self.substeps = config.wrist.substeps
        self.peg_length_m = config.geometry.peg_length_m
        m = self.model
        self._mocap = m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, HOLE_BODY)]
        self._peg_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, PEG_BODY)
        self._peg_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, PEG_GEOM)
        self._site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, FT_SITE)
        force_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "ft_force")
        torque_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "ft_torque")
        self._force_adr = m.sensor_adr[force_id]
        self._torque_adr = m.sensor_adr[torque_id]
        self._raw = np.zeros(6)
        self._warning_base = [0] * len(_INSTABILITY_WARNINGS)
        # The compiled (nominal) values a task variant changes in place; `apply_variant` writes
        # these back when a variant is off, so an env without variants runs on the exact
        # compiled model.
        self._base = {
            "friction": m.geom_friction[:, 0].copy(),
            "geom_pos": m.geom_pos[self._peg_geom].copy(),
            "geom_quat": m.geom_quat[self._peg_geom].copy(),
            "body_ipos": m.body_ipos[self._peg_body].copy(),
            "body_iquat": m.body_iquat[self._peg_body].copy(),
        }
        self._hole_quat = np.array([1.0, 0.0, 0.0, 0.0])
        self._tip_local = np.array([0.0, 0.0, -self.peg_length_m])  # peg tip in the site frame
        self._grasp_moved = False

    def apply_variant(self, hole_quat: NDArray[np.float64] | None = None,
                      grasp: tuple[NDArray[np.float64], NDArray[np.float64],
                                   NDArray[np.float64]] | None = None,
                      friction: float | None = None,
                      rotational_stiffness_nm_per_rad: float | None = None) -> None:
        """Change the compiled model in place for one episode (no recompilation); None keeps
        the compiled value. `hole_quat` (w, x, y, z) is the hole's orientation (its top-centre
        pivot stays at the mocap position; set at `reset`); `grasp` = (geom centre, geom quat,
        tip position) of the peg relative to the sensor site (`scene.grasp_pose`); `friction`
        the sliding coefficient of every geom (a pair uses the larger of its two); the
        rotational stiffness sets each hinge actuator's kp and its critically damped kv. Call
        before `reset`, which starts the episode on the changed model."""
        m, b = self.model, self._base
        self._hole_quat = (np.array([1.0, 0.0, 0.0, 0.0]) if hole_quat is None
                           else np.asarray(hole_quat, dtype=float))
        m.geom_friction[:, 0] = b["friction"] if friction is None else friction
        self._set_rotational_stiffness(rotational_stiffness_nm_per_rad)
        if grasp is None and not self._grasp_moved:
            return
        if grasp is None:
            geom_pos, geom_quat = b["geom_pos"], b["geom_quat"]
            self._tip_local = np.array([0.0, 0.0, -self.peg_length_m])
        else:
            geom_pos, geom_quat, self._tip_local = (np.asarray(v, dtype=float) for v in grasp)
        # The peg is the body's only geom: its centre of mass and principal axes follow it.
        m.geom_pos[self._peg_geom] = geom_pos
        m.geom_quat[self._peg_geom] = geom_quat
        m.body_ipos[self._peg_body] = geom_pos if grasp is not None else b["body_ipos"]
        m.body_iquat[self._peg_body] = geom_quat if grasp is not None else b["body_iquat"]
        mujoco.mj_setConst(m, self.data)  # inertia-derived constants (scratch use of data)
        self._grasp_moved = grasp is not None

    def _set_rotational_stiffness(self, stiffness_nm_per_rad: float | None) -> None:
        """Each hinge actuator's kp and its critically damped kv (None: the compiled ones)."""
        m, b = self.model, self._base
        if stiffness_nm_per_rad is None:
            m.actuator_gainprm[self._rot_actuators] = b["gainprm"]
            m.actuator_biasprm[self._rot_actuators] = b["biasprm"]
        else:
            kp, kv = rotational_gains(self.config, stiffness_nm_per_rad)
            m.actuator_gainprm[self._rot_actuators, 0] = kp
            m.actuator_biasprm[self._rot_actuators, 1] = -kp
            m.actuator_biasprm[self._rot_actuators, 2] = -kv

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def reset(self, hole_xy: NDArray[np.float64], flange_pose: NDArray[np.float64]) -> None:
        """Put the hole at `hole_xy` (top surface at z = 0) and the wrist at rest at
        `flange_pose` = (x, y, z, rx, ry, rz) with the command equal to it."""
        mujoco.mj_resetData(self.model, self.data)
        self._warning_base = [self.data.warning[w].number for w in _INSTABILITY_WARNINGS]
        self.data.mocap_pos[self._mocap] = [hole_xy[0], hole_xy[1], 0.0]
        self.data.mocap_quat[self._mocap] = self._hole_quat
        self.data.qpos[self._qpos_adr] = flange_pose
        self.data.ctrl[:] = flange_pose
        mujoco.mj_forward(self.model, self.data)

    def command(self, flange_pose: NDArray[np.float64]) -> None:
        """Set the stiffness controller's commanded pose x_c (m, rad)."""
        self.data.ctrl[:] = flange_pose

    def tick(self) -> None:
        """Advance one control period; raise `SimulationUnstable` on any instability sign.

        On a bad acceleration MuJoCo warns and silently resets the state (time back to 0), so a
        clock that fails to advance is the cheap per-tick symptom; the warning counters are read
        only then (reading them every tick cost 7 % of a probe's wall time). Warnings that do
        not reset (a full contact buffer) are caught by `check()` at the end of each motion.
        """
        before = self.data.time
        mujoco.mj_step(self.model, self.data, nstep=self.substeps)
        if self.data.time <= before:
            names = ", ".join(self.warnings_since_reset()) or "a state reset"
            raise SimulationUnstable(f"MuJoCo warned {names} at t={before:.4f}s")

    def check(self) -> None:
        """Raise `SimulationUnstable` if any instability warning fired since `reset`."""
        names = self.warnings_since_reset()
        if names:
            raise SimulationUnstable(f"MuJoCo warned {', '.join(names)} by t={self.time_s:.4f}s")

    def warnings_since_reset(self) -> list[str]:
        """Names of the instability warnings raised since the last `reset`."""
        return [w.name for w, base in zip(_INSTABILITY_WARNINGS, self._warning_base, strict=True)
                if self.data.warning[w].number != base]

    def raw_wrench(self) -> NDArray[np.float64]:
        """Force (N) and torque (N·m) the flange exerts on the peg, in the sensor frame."""
        sd = self.data.sensordata
        self._raw[:3] = sd[self._force_adr:self._force_adr + 3]
        self._raw[3:] = sd[self._torque_adr:self._torque_adr + 3]
        return self._raw.copy()

    def flange_pose(self) -> NDArray[np.float64]:
        """Measured wrist pose x (m, rad): the joint positions of the Cartesian chain."""
        return self.data.qpos[self._qpos_adr].copy()

    def peg_tip_z(self) -> float:
        """Height of the peg's bottom face centre above the hole's top surface (m), with the
        grasp (`apply_variant`) but neglecting the wrist's own small rotation."""
        return float(self.data.site_xpos[self._site][2] + self._tip_local[2])

    def sensor_xyz(self) -> NDArray[np.float64]:
        """World position of the F/T sensor site (m), where the moments are taken."""
        return self.data.site_xpos[self._site].copy()

    def peg_tip_xyz(self) -> NDArray[np.float64]:
        """World position of the peg's bottom face centre (m), following the peg's tilt and
        the grasp."""
        rot = self.data.site_xmat[self._site].reshape(3, 3)
        return self.data.site_xpos[self._site] + rot @ self._tip_local

    def hole_xy(self) -> NDArray[np.float64]:
        return self.data.mocap_pos[self._mocap][:2].copy()

    def hole_axis(self) -> NDArray[np.float64]:
        """Unit vector of the bore's axis in the world (the hole body's z axis; (0, 0, 1)
        unless the hole is tilted)."""
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, self.data.mocap_quat[self._mocap])
        return rot.reshape(3, 3)[:, 2].copy()

    def peg_contacts(self) -> int:
        """Number of active contacts involving the peg."""
        d = self.data
        geom1 = d.contact.geom1[:d.ncon]
        geom2 = d.contact.geom2[:d.ncon]
        return int(np.count_nonzero((geom1 == self._peg_geom) | (geom2 == self._peg_geom)))

    def max_penetration_m(self) -> float:
        """Deepest interpenetration among the peg's active contacts (m, >= 0), measured from
        where the contact starts pushing: a pair with detection margins touches at the sum of
        them (MuJoCo's `includemargin`), so that is the surface the soft contact sinks into."""
        d = self.data
        if d.ncon == 0:
            return 0.0
        mask = (d.contact.geom1[:d.ncon] == self._peg_geom) | (
            d.contact.geom2[:d.ncon] == self._peg_geom)
        if not mask.any():
            return 0.0
        depth = d.contact.includemargin[:d.ncon][mask] - d.contact.dist[:d.ncon][mask]
        return float(max(0.0, depth.max()))
