"""The Panda embodiment (issue 22) against closed forms and the Cartesian wrist, and the
Cartesian default's bit-identity with the code before the arm existed.

What would make these fail, and the measured margins (this machine, MuJoCo 4.0.1):
- Cartesian stiffness at the nominal pose, pushed with 5 N at the F/T site: (10.009, 10.000,
  2.003) N/mm (bound 5 %); cross-axis displacement < 1 % of the pushed axis'; rotation, 2 N·m
  about each axis: 19999.5-20000.1 N·m/rad (target 2e4).
- GAC steady force v(1-γ)/K_a = 5 N: 4.991-4.996 N on the plate (bound 3 %).
- instability: an absurd rotational stiffness ends the episode "unstable", as on the wrist.
- grasp offset r: the moment changes by r × F, its main component to 0.2 % (bound 2 %); the
  rest is the friction-locked lateral force's moment (see the test).
Skipped without the [arm] extra (the skip says so); the bit-identity test never is.
"""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from peg_env.config import ConfigError, build_config
from peg_env.diagnostics import run_probe
from peg_env.env import PegInHoleEnv
from peg_env.physics import SimulationUnstable

DATA = Path(__file__).resolve().parent / "data"
UNBOUNDED_BOX = "ignore:.*observation space m.* value is.*infinity"  # as in test_gym_contract
PEG_LENGTH_M = 0.05
HAVE_ARM = importlib.util.find_spec("gymnasium_robotics") is not None
needs_arm = pytest.mark.skipif(not HAVE_ARM, reason="the [arm] extra (gymnasium-robotics) is "
                               "not installed: pip install 'pih[arm]'")


# -- the Cartesian default is untouched ---------------------------------------------------------

def _record(**overrides: object) -> tuple[np.ndarray, np.ndarray]:
    """Observations and (offset x y, sim_time, peak_force, probes, reward, terminated,
    truncated) of 3 episodes (seeds 0-2) of up to 3 random steps each."""
    env = PegInHoleEnv(**overrides)
    obs_rows, info_rows = [], []
    for episode in range(3):
        obs, info = env.reset(seed=episode)
        rng = np.random.default_rng(episode)
        obs_rows.append(obs)
        info_rows.append([*info["offset"], info["sim_time"], info["peak_force"],
                          info["probes"]])
        for _ in range(3):
            obs, reward, terminated, truncated, info = env.step(rng.uniform(-0.004, 0.004, 2))
            obs_rows.append(obs)
            info_rows.append([*info["offset"], info["sim_time"], info["peak_force"],
                              info["probes"], reward, terminated, truncated])
            if terminated or truncated:
                break
    infos = [np.pad(np.array(row, dtype=float), (0, 8 - len(row))) for row in info_rows]
    return np.array(obs_rows), np.array(infos)


@pytest.mark.parametrize("case", ["dmp", "hover_grasp"])
def test_cartesian_default_is_bit_identical_to_before_the_arm(case: str) -> None:
    """Recorded at b33a4a4 (before issue 22) with this same `_record`, when the contact margin
    was 0 (issue 21 made 5 µm the default; the margin is held at its old value so the test
    still checks that the arm left the Cartesian physics alone); regenerate only for a
    deliberate change of the Cartesian physics."""
    overrides = {} if case == "dmp" else {"mode": "hover", "grasp_offset_m": (0.002, 0.0)}
    overrides["contact__margin_m"] = 0.0
    expected = np.load(DATA / "cartesian_episodes_b33a4a4.npz")
    obs, info = _record(**overrides)
    np.testing.assert_array_equal(obs, expected[f"{case}_obs"])
    np.testing.assert_array_equal(info, expected[f"{case}_info"])


def test_missing_arm_extra_is_one_line_naming_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    from peg_env import panda

    monkeypatch.setattr(panda.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(panda.ArmExtraMissing, match=r"pip install 'pih\[arm\]'"):
        PegInHoleEnv(embodiment="panda")


# -- the arm ---------------------------------------------------------------------------------

def _arm(**overrides: object) -> PegInHoleEnv:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return PegInHoleEnv(config="panda", mode="hover", **overrides)


@needs_arm
def test_preset_and_key_select_the_same_arm() -> None:
    assert build_config("panda") == build_config(embodiment="panda")
    assert build_config("panda").config_hash() != build_config().config_hash()


@needs_arm
def test_cartesian_stiffness_at_the_nominal_pose_matches_the_wrist() -> None:
    """Push the F/T site with 5 N along each axis (the peg's weight point corrected to the site)
    and read the static displacement: K within 5 % of (10, 10, 2) N/mm, little coupling."""
    env = _arm()
    physics = env.physics
    pose = physics.nominal_pose
    target = np.array(env.config.wrist.stiffness_n_per_m)
    for axis in range(3):
        physics.reset(np.zeros(2), pose)
        force = np.zeros(3)
        force[axis] = 5.0
        lever = physics.data.xipos[physics._peg_body] - physics.data.site_xpos[physics._site]
        physics.data.xfrc_applied[physics._peg_body] = np.r_[force, -np.cross(lever, force)]
        for _ in range(420):  # 1.5 s: settled to < 1e-4 of the displacement
            physics.tick()
        moved = physics.flange_pose()[:3] - pose[:3]
        assert force[axis] / moved[axis] == pytest.approx(target[axis], rel=0.05)
        others = np.delete(moved, axis)
        assert np.all(np.abs(others) < 0.01 * abs(moved[axis])), moved
    k_rot = env.config.wrist.rotational_stiffness_nm_per_rad
    for axis in range(3):  # rotation: 2 N·m about each axis (measured 19999.5-20000.1 N·m/rad)
        physics.reset(np.zeros(2), pose)
        torque = np.zeros(3)
        torque[axis] = 2.0
        physics.data.xfrc_applied[physics._peg_body] = np.r_[np.zeros(3), torque]
        for _ in range(420):
            physics.tick()
        turned = physics.flange_pose()[3:] - pose[3:]
        assert torque[axis] / turned[axis] == pytest.approx(k_rot, rel=0.05)


@needs_arm
@pytest.mark.parametrize("offset", [(0.005, 0.0), (0.0, -0.006), (0.004, 0.004)])
def test_gac_steady_force_matches_the_closed_form(offset: tuple[float, float]) -> None:
    env = _arm()
    gac = env.config.gac
    expected = gac.approach_speed_m_per_s * (1 - gac.gamma) / gac.accommodation_gain_m_per_n_s
    result = run_probe(env, offset)
    assert result.converged and not result.inserted
    assert result.wrench[2] == pytest.approx(expected, rel=0.03)


@needs_arm
def test_aligned_insertion_succeeds() -> None:
    env = _arm()
    env.reset(seed=0, options={"offset": (0.0, 0.0)})
    _, reward, terminated, _, info = env.step([0.0, 0.0])
    assert terminated and info["inserted"] and reward > 0.9


@needs_arm
def test_instability_ends_the_episode_as_on_the_wrist(monkeypatch) -> None:
    """At 1e8 N·m/rad of rotational stiffness the arm holds at rest and blows up once it moves,
    which ends the episode. An instability during the approach makes reset refuse; that is
    forced here through the physics' own check, because where an absurd stiffness blows up at
    rest is a matter of rounding (1e10 did on 2026-12-15's machine and did not on
    2026-12-17's, with the same MuJoCo 4.0.1)."""
    env = PegInHoleEnv(config="panda", mode="hover")
    physics = env.prober.physics
    real_tick = physics.tick

    def unstable_tick() -> None:
        real_tick()
        raise SimulationUnstable(f"MuJoCo warned mjWARN_BADQACC at t={physics.time_s:.4f}s")

    monkeypatch.setattr(physics, "tick", unstable_tick)
    with pytest.raises(SimulationUnstable, match="approach at reset is unstable"):
        env.reset(seed=0)
    env = PegInHoleEnv(config="panda", mode="hover", rotational_stiffness_nm_per_rad=1e8)
    obs, _ = env.reset(seed=0, options={"offset": (0.004, 0.0)})
    obs, _, terminated, truncated, info = env.step([0.0, 0.0])
    assert info["failure"] == "unstable" and truncated and not terminated
    assert np.all(np.isfinite(obs))
    assert "MuJoCo" in info["unstable_reason"]


@needs_arm
def test_grasp_offset_shifts_the_moment_by_r_cross_f() -> None:
    """tests/test_variants.py's check, on the arm: the same contact read by a centred and an
    offset peg differs in moment by r × F."""
    r = (0.003, 0.0)
    tilt = dict(grasp_tilt_rad=np.radians(2.0), grasp_tilt_direction_rad=0.5)
    centred = run_probe(_arm(**tilt), (0.025, 0.0))
    offset = run_probe(_arm(grasp_offset_m=r, **tilt), (0.025, 0.0))
    assert centred.converged and offset.converged
    predicted = np.cross([r[0], r[1], 0.0], offset.wrench[:3])
    change = offset.wrench[3:] - centred.wrench[3:]
    # Unlike the wrist's, the arm's lateral force is locked by friction at impact (its inertia
    # couples axes) and differs between the two pegs by a few 0.01 N; at the contact, up to a
    # peg length below the site, that adds up to L |ΔF| to the moment (measured: 1.1e-3 N·m
    # of a 0.015 N·m change, whose r × F component matched to 0.2 %).
    lever = PEG_LENGTH_M * np.linalg.norm(offset.wrench[:3] - centred.wrench[:3])
    assert np.linalg.norm(change - predicted) < 0.02 * np.linalg.norm(predicted) + lever, (
        change, predicted)
    assert change[1] == pytest.approx(predicted[1], rel=0.02)


@needs_arm
@pytest.mark.filterwarnings(UNBOUNDED_BOX)
def test_check_env_passes_on_the_arm() -> None:
    env = PegInHoleEnv(config="panda")
    check_env(env, skip_render_check=True)
    env.close()


@needs_arm
def test_site_jacobian_agrees_with_mujoco() -> None:
    import mujoco

    physics = _arm().physics
    q = physics.q_nominal + 0.1
    mine = physics.site_jacobian(q)
    kin = physics._kin
    mujoco.mj_comPos(physics.model, kin)
    jacp, jacr = np.zeros((3, physics.model.nv)), np.zeros((3, physics.model.nv))
    mujoco.mj_jacSite(physics.model, kin, jacp, jacr, physics._site)
    np.testing.assert_allclose(mine, np.vstack([jacp, jacr])[:, physics._dadr], atol=1e-12)


@needs_arm
def test_capture_radius_and_penetration_as_for_the_wrist() -> None:
    """Measured (1 mm clearance): capture radius 1055 µm along +x, 1031 µm along +y (the wrist:
    996 µm both), penetration at rest on the rim 140 nm (the wrist: 34 nm). The arm captures
    a little further: the impact slides it and its compliance tilts it (results/arm)."""
    from peg_env.diagnostics import capture_radius_m, resting_penetration_m

    env = _arm()
    c = env.config.geometry.radial_clearance_m
    for direction in (0.0, np.pi / 2):
        radius = capture_radius_m(env, direction, upper_m=0.003, tolerance_m=c / 50)
        assert c < radius < 1.1 * c, (direction, radius)
    assert resting_penetration_m(env, (0.004, 0.0))["penetration_m"] < 1e-6


@needs_arm
def test_an_unreachable_base_position_names_the_key() -> None:
    with pytest.raises(ConfigError, match=r"wrist.arm_base_xyz_m .* cannot reach"):
        PegInHoleEnv(config="panda", arm_base_xyz_m=(-1.5, 0.0, -0.1))


@needs_arm
def test_a_sensor_model_applies_to_the_arm_unchanged() -> None:
    """The real-sensor preset's noise on the arm: the tared reading's spread at rest is the
    configured standard deviation (the sensor never sees which body carries it)."""
    env = _arm(force_noise_std_n=0.05)
    env.reset(seed=0, options={"offset": (0.004, 0.0)})
    readings = np.array([env.prober.read(env.np_random)[:3] for _ in range(400)])
    assert np.std(readings, axis=0) == pytest.approx([0.05] * 3, rel=0.15)
    assert np.abs(readings.mean(axis=0)).max() < 0.01


@needs_arm
def test_moving_the_hole_changes_the_arm_stiffness() -> None:
    """The closed form (J K_q⁻¹ Jᵀ)⁻¹ over the region's x extent: K_x at the design pose, and
    measured to change across the 12 cm (K_z: 2.0 N/mm at the centre, 8.9 at x = -6 cm)."""
    from peg_env.arm import workspace_map

    physics = _arm().physics
    maps = workspace_map(physics, np.array([-0.06, 0.0, 0.06]), np.array([0.0]))
    stiffness = maps["stiffness_n_per_m"][0]
    np.testing.assert_allclose(stiffness[1], physics.config.wrist.stiffness_n_per_m, rtol=1e-4)
    assert stiffness[0, 2] > 1.5 * stiffness[1, 2]
    assert np.all(maps["joint_margin_rad"] > 0.5)


def test_cli_without_the_arm_extra_is_a_one_line_error(monkeypatch: pytest.MonkeyPatch) -> None:
    from typer.testing import CliRunner

    from cli import app
    from peg_env import panda

    monkeypatch.setattr(panda.importlib.util, "find_spec", lambda name: None)
    result = CliRunner().invoke(app, ["config", "--config", "panda"])
    assert result.exit_code == 2, result.output
    errors = [line for line in result.output.splitlines() if line.startswith("Error: ")]
    assert len(errors) == 1 and "pih[arm]" in errors[0], result.output
    assert "Traceback" not in result.output


@needs_arm
def test_an_unreachable_hole_is_refused_at_reset() -> None:
    env = _arm()
    with pytest.raises(ValueError, match="cannot reach the flange pose"):
        env.reset(seed=0, options={"hole_xy": (0.6, 0.0)})
