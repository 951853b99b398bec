"""Task variants (issue 11): each variant's physics against a closed form or a geometric
prediction, the per-episode draws, the presets, and bit-identity with every variant off.

What would make these fail, and the measured margins (this machine, MuJoCo 3.x):
- grasp offset r: the sensor moment changes by r × F to 0.1 % (bound 2 %). The test uses a peg
  tilted 2° in the gripper so that it touches the plate at one point: a flat face on a flat
  surface is statically indeterminate, and there the centred and the offset peg split the load
  differently (measured: 15-30 % of r × F), which says nothing about the sensor. The split is
  the wrist's: it turns under the offset force's moment and the flat face's load moves toward
  its axis; at 10x the rotational stiffness the support moves by >= 0.96 of the offset
  (`test_a_flat_contacts_support_follows_the_grasp_offset_as_the_wrist_stiffens`).
- soft wrist: static tilt under an applied moment M equals M/k to < 0.1 % (bound 3 %).
- tilted hole (3°): a vertical peg resting flat on the plate touches only its uphill edge, so
  the centre of pressure computed from the wrench lies at r·(-cos φ, -sin φ), at the offset and
  at its mirror alike (measured within 0.4 mm = 4 % of r; bound 6 %); at zero tilt the mirror
  would put the two on opposite sides.
- tight clearances: capture radius 1.055 × clearance at 0.2 mm (bound 1.2); at 0.05 mm it is
  1.245 × (strict xfail below: a contact artifact, see there); penetration 25-30 nm.
"""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import peg_env  # noqa: F401  (registers PegInHole-v0)
from peg_env.config import PRESETS_DIR, ConfigError, build_config, preset_names
from peg_env.diagnostics import capture_radius_m, resting_penetration_m, run_probe
from peg_env.env import PegInHoleEnv
from peg_env.probe import distance_to_axis

ROOT = Path(__file__).resolve().parents[1]
UNBOUNDED_BOX = "ignore:.*observation space m.* value is.*infinity"  # as in test_gym_contract
PEG_LENGTH_M = 0.05
PEG_RADIUS_M = 0.01


def _env(**overrides: object) -> PegInHoleEnv:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return PegInHoleEnv(mode="hover", **overrides)


# -- every variant off: bit-identical to before --------------------------------------------------

# Observations of reset(seed=7) and then steps (0, 0), (0.002, -0.001), recorded at git HEAD
# 0d35c70 (before the variants existed; `git archive` of it run on this venv) by:
#   env = PegInHoleEnv(**kw); obs, _ = env.reset(seed=7); env.step((0, 0)); env.step((.002, -.001))
# and printed with obs.tolist(). Regenerate them only for a deliberate change of the physics.
HEAD_OBS = {
    "hover": ({"mode": "hover"}, [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [-1.2664277164731175e-05, -0.0003023821918759495, 4.983869552612305,
         0.012557010166347027, -0.0023630494251847267, -1.1625094487044407e-07],
        [-0.00014550141349900514, -0.00028141302755102515, 4.983869552612305,
         0.011169783771038055, -0.005730998702347279, 1.2779213243163667e-08]]),
    "hover_noise": ({"mode": "hover", "force_noise_std_n": 0.05, "torque_noise_std_nm": 0.001}, [
        [-0.013706892728805542, -0.044529590755701065, -0.02273353934288025,
         -0.0009916465496644378, 6.014360405970365e-05, 0.001340215210802853],
        [0.006015886552631855, 0.0031956969760358334, 4.9626898765563965,
         0.012232515960931778, -0.0022909906692802906, -9.465967013966292e-05],
        [0.013938621617853642, -0.017909714952111244, 4.9540276527404785,
         0.010951926000416279, -0.005687966011464596, -5.2133251301711425e-05]]),
    "dmp_noise": ({"force_noise_std_n": 0.05, "torque_noise_std_nm": 0.001}, [
        [0.029169118031859398, -0.0645446628332138, 0.017334003001451492,
         -0.0016882041236385703, -0.002035328885540366, -0.000304476881865412],
        [-0.014700048603117466, 0.00010029067925643176, 4.970655918121338,
         0.012514579109847546, -0.0022687462624162436, 5.1194714615121484e-05]]),
}
HEAD_OFFSET = [0.002501909332093339, 0.007944276019391511]


@pytest.mark.parametrize("case", sorted(HEAD_OBS))
def test_every_variant_off_is_bit_identical_to_head(case: str) -> None:
    overrides, expected = HEAD_OBS[case]
    env = PegInHoleEnv(**overrides, contact__margin_m=0.0)  # the margin then (issue 21: 5 µm)
    obs, info = env.reset(seed=7)
    assert info["offset"].tolist() == HEAD_OFFSET
    got = [obs]
    for action in [(0.0, 0.0), (0.002, -0.001)][:len(expected) - 1]:
        got.append(env.step(action)[0])
    for g, e in zip(got, expected, strict=True):
        np.testing.assert_array_equal(g, np.array(e, dtype=np.float32))


# -- 2. grasp error --------------------------------------------------------------------------------

@pytest.mark.parametrize("r", [(0.003, 0.0), (0.0015, -0.0025)])
def test_grasp_offset_shifts_the_moment_by_r_cross_f(r: tuple[float, float]) -> None:
    """The same contact (the tilted peg's lowest edge point on the plate, 25 mm from the hole)
    read by a centred and an offset peg: ΔM = r × F, ΔF = 0. An offset is measured from the
    taught pose, where the fixed grasp's tip is centred, so one offset puts both tips (and so
    both pegs, tilted alike) at the same place."""
    tilt = dict(grasp_tilt_rad=np.radians(2.0), grasp_tilt_direction_rad=0.5)
    where = (0.025, 0.0)
    centred = run_probe(_env(**tilt), where)
    offset = run_probe(_env(grasp_offset_m=r, **tilt), where)
    assert centred.converged and offset.converged
    predicted = np.cross([r[0], r[1], 0.0], offset.wrench[:3])
    assert np.linalg.norm(predicted) > 0.01  # N·m: well above the moment noise
    change = offset.wrench[3:] - centred.wrench[3:]
    assert np.linalg.norm(change - predicted) < 0.02 * np.linalg.norm(predicted), (change,
                                                                                   predicted)
    assert np.allclose(offset.wrench[:3], centred.wrench[:3], atol=0.01)


def test_grasp_moves_the_peg_not_the_sensor() -> None:
    env = _env(grasp_offset_m=(0.003, -0.001))
    env.reset(options={"offset": (0.0, 0.0)})
    site = env.physics.data.site_xpos[env.physics._site]
    assert np.allclose(env.physics.peg_tip_xyz()[:2] - site[:2], [0.003, -0.001], atol=1e-6)
    assert env.physics.data.sensordata.size == 6  # the F/T sensor stays at the flange site


def test_offsets_are_measured_from_the_taught_pose_of_a_fixed_grasp() -> None:
    """A fixed grasp error is a calibration error a demonstration records: offset (0, 0) is the
    wrist pose that centres the tip (L sin α sideways for a tilt α, plus the offset r), and the
    peg inserts there on its first probe."""
    length, alpha, r = 0.05, np.radians(2.0), np.array([0.003, -0.001])
    env = _env(grasp_offset_m=tuple(r), grasp_tilt_rad=alpha, grasp_tilt_direction_rad=0.0)
    _, info = env.reset(seed=3, options={"offset": (0.0, 0.0)})
    assert np.allclose(info["tip_offset"], 0.0, atol=1e-12)
    site = env.physics.data.site_xpos[env.physics._site][:2]
    # The axis leans toward +x from tip to sensor, so the tip sits at -x of the grasp point.
    assert np.allclose(site, -(r - [length * np.sin(alpha), 0.0]), atol=1e-5)
    _, _, terminated, _, info = env.step((0.0, 0.0))
    assert terminated and info["inserted"] and info["probes"] == 1


def test_a_regrasp_is_not_in_the_taught_pose() -> None:
    """A grasp re-drawn every episode is unknown to the robot: offsets stay measured from the
    hole, and the tip sits off by the drawn grasp (what the oracle reads)."""
    env = _env(grasp_offset_max_m=0.003)
    _, info = env.reset(seed=5, options={"offset": (0.001, 0.002)})
    v = info["variant"]
    assert info["offset"] == pytest.approx([0.001, 0.002], abs=1e-9)
    drawn = np.array([v["grasp_offset_x_m"], v["grasp_offset_y_m"]])
    assert np.linalg.norm(drawn) > 1e-4
    assert np.allclose(info["tip_offset"], info["offset"] + drawn, atol=1e-9)


# -- 3. soft wrist ---------------------------------------------------------------------------------

@pytest.mark.parametrize("k", [5.0, 100.0])
def test_soft_wrist_static_tilt_is_moment_over_stiffness(k: float) -> None:
    env = _env(rotational_stiffness_nm_per_rad=k)
    env.reset(options={"offset": (0.004, 0.0)})
    moment = np.array([0.01, -0.02, 0.0])  # N·m, applied to the peg in free space
    env.physics.data.xfrc_applied[env.physics._peg_body, 3:] = moment
    for _ in range(round(2.0 / env.config.wrist.control_dt_s)):
        env.physics.tick()
    tilt = env.physics.flange_pose()[3:5]
    env.physics.data.xfrc_applied[:] = 0.0
    assert tilt == pytest.approx(moment[:2] / k, rel=0.03)


def test_soft_wrist_tilts_on_the_rim_by_the_sensed_moment() -> None:
    k = 20.0
    env = _env(config="soft-wrist")
    assert env.config.wrist.rotational_stiffness_nm_per_rad == k
    result = run_probe(env, (0.004, 0.0))
    assert result.converged and not env.physics.warnings_since_reset()
    tilt_y = env.physics.flange_pose()[4]
    assert abs(tilt_y) > 1e-4  # rad: the peg visibly tilts (stiff preset: ~1e-7)
    assert tilt_y == pytest.approx(result.wrench[4] / k, rel=0.03)


# -- 1. tilted hole --------------------------------------------------------------------------------

ALPHA = np.radians(3.0)


@pytest.mark.parametrize("phi", [0.0, 2.0])
def test_tilted_hole_wrench_follows_the_uphill_edge(phi: float) -> None:
    """Prediction: a vertical peg resting on the plate (fully off the hole, |offset| = 23 mm)
    touches only its uphill edge, so the centre of pressure x = -(My + L Fx)/Fz,
    y = (Mx - L Fy)/Fz lies at r·(-cos φ, -sin φ) for the offset and for its mirror; a peg whose
    axis is aligned with the hole's inserts."""
    env = _env(hole_tilt_rad=ALPHA, hole_tilt_direction_rad=phi)
    axis = np.array([np.sin(ALPHA) * np.cos(phi), np.sin(ALPHA) * np.sin(phi), np.cos(ALPHA)])
    env.reset(options={"offset": tuple(PEG_LENGTH_M * axis[:2])})  # tip above the hole centre
    aligned = env.prober.commanded.copy()
    aligned[3] = np.arctan2(-axis[1], axis[2])  # hinge x, then hinge y: z -> axis
    aligned[4] = np.arcsin(axis[0])
    env.prober.move_to(aligned, env.np_random)
    assert env.prober.probe(env.np_random).inserted
    # The GAC pushes along world z, so the tip went straight down below the top centre; the
    # bore is judged along its own axis, from which that point lies depth·sin α away.
    np.testing.assert_allclose(env.physics.hole_axis(), axis, atol=1e-12)
    tip = env.physics.peg_tip_xyz()
    centre = np.array([*env.physics.hole_xy(), 0.0])
    assert np.hypot(*(tip[:2] - centre[:2])) < 1e-6
    assert distance_to_axis(tip, centre, axis) == pytest.approx(-tip[2] * np.sin(ALPHA), rel=0.01)
    uphill = -PEG_RADIUS_M * np.array([np.cos(phi), np.sin(phi)])
    for sign in (1.0, -1.0):
        w = run_probe(env, tuple(sign * 0.023 * np.array([np.cos(phi), np.sin(phi)]))).wrench
        centre = np.array([-(w[4] + PEG_LENGTH_M * w[0]), w[3] - PEG_LENGTH_M * w[1]]) / w[2]
        assert np.linalg.norm(centre - uphill) < 0.06 * PEG_RADIUS_M, (sign, centre, uphill)


def test_hole_tilt_is_set_in_place_at_reset() -> None:
    env = PegInHoleEnv(mode="hover", config="tilted")
    model = env.physics.model
    tilts = []
    for seed in range(4):
        env.reset(seed=seed)
        assert env.physics.model is model  # no recompilation
        quat = env.physics.data.mocap_quat[0]
        tilts.append(2 * np.arccos(min(1.0, quat[0])))
        assert tilts[-1] == pytest.approx(env.variant_params()["hole_tilt_rad"], abs=1e-9)
    assert 0 < min(tilts) and max(tilts) <= np.radians(3.0) and len(set(tilts)) == 4


# -- 4. tight clearance ----------------------------------------------------------------------------

def test_tight_clearance_capture_radius_and_penetration() -> None:
    env = _env(config="tight-0.2")
    c = env.config.geometry.radial_clearance_m
    radius = capture_radius_m(env, 0.0, upper_m=0.003, tolerance_m=c / 50)
    assert abs(radius - c) < 0.2 * c, radius
    assert resting_penetration_m(env, (0.004, 0.0))["penetration_m"] < 0.1 * c


def test_tightest_clearance_capture_radius_within_20_percent() -> None:
    """Without a contact margin this measured 62 µm (1.245 × 50 µm): where the face overhangs
    the rim, a wedge it overlapped in a sliver got a lateral normal and pushed the peg 10-13 µm
    toward the bore. The 5 µm default margin (the landing artefact's fix) gives 51 µm."""
    env = _env(config="tight-0.05")
    c = env.config.geometry.radial_clearance_m
    assert resting_penetration_m(env, (0.004, 0.0))["penetration_m"] < 0.1 * c
    radius = capture_radius_m(env, 0.0, upper_m=0.003, tolerance_m=c / 50)
    assert abs(radius - c) < 0.2 * c, radius


def test_ring_segments_must_resolve_the_clearance() -> None:
    with pytest.raises(ConfigError, match=r"geometry\.ring_segments = 48 is invalid: must be at "
                                          r"least 64"):
        build_config(radial_clearance_m=0.00005)
    build_config(radial_clearance_m=0.00005, ring_segments=64)


# -- 5. repeatability ------------------------------------------------------------------------------

def test_repeatability_error_has_the_configured_spread_and_does_not_accumulate() -> None:
    def errors(seed: int) -> np.ndarray:
        env = _env(pose_repeatability_m=3e-5)
        env.reset(seed=seed, options={"offset": (0.004, 0.0)})
        nominal = env.prober.commanded.copy()
        out = []
        for i in range(240):
            step = np.array([0.001 if i % 2 == 0 else -0.001, 0.0])
            target = env.prober.commanded.copy()
            target[:2] += step
            nominal[:2] += step
            env.prober.move_to(target, env.np_random)
            out.append(env.prober.commanded[:2] - nominal[:2])
        return np.array(out)

    a = errors(3)
    np.testing.assert_array_equal(a, errors(3))
    assert a.std(axis=0) == pytest.approx([1e-5, 1e-5], rel=0.15)  # ±0.03 mm = 3σ
    assert abs(a[:120].std() - a[120:].std()) < 0.25e-5  # a fresh error each move, no walk


# -- per-episode draws, info, presets --------------------------------------------------------------

def test_randomized_draws_are_seeded_in_range_and_in_info() -> None:
    env = PegInHoleEnv(mode="hover", config="randomized")
    v = env.config.variation
    seen = []
    for seed in range(5):
        _, info = env.reset(seed=seed)
        params = info["variant"]
        assert params == env.variant_params() and all(isinstance(x, float) for x in params.values())
        assert 0 <= params["hole_tilt_rad"] <= v.hole_tilt_max_rad
        assert np.hypot(params["grasp_offset_x_m"], params["grasp_offset_y_m"]) \
            <= v.grasp_offset_max_m
        assert 0.1 <= params["friction"] <= 0.8
        assert env.physics.model.geom_friction[0, 0] == params["friction"]
        assert 5.0 <= params["rotational_stiffness_nm_per_rad"] <= 100.0
        seen.append(params)
    _, info = env.reset(seed=2)
    assert info["variant"] == seen[2]
    assert len({p["friction"] for p in seen}) == 5


def test_defaults_report_the_neutral_variant() -> None:
    _, info = _env().reset(seed=0)
    assert info["variant"] == {
        "hole_tilt_rad": 0.0, "hole_tilt_direction_rad": 0.0, "grasp_offset_x_m": 0.0,
        "grasp_offset_y_m": 0.0, "grasp_tilt_rad": 0.0, "grasp_tilt_direction_rad": 0.0,
        "friction": 0.3, "rotational_stiffness_nm_per_rad": 20000.0}


def test_a_variant_episode_restores_the_nominal_model_after_it() -> None:
    """One env switching between a drawn variant and none runs the nominal model again."""
    env = PegInHoleEnv(mode="hover")
    before = env.reset(seed=7, options={"offset": (0.004, 0.0)})[0], env.step((0.0, 0.0))[0]
    env.physics.apply_variant(grasp=(np.array([0.002, 0.0, -0.025]), np.array([1.0, 0, 0, 0]),
                                     np.array([0.002, 0.0, -0.05])), friction=0.7,
                              rotational_stiffness_nm_per_rad=10.0)
    env.physics.apply_variant()
    after = env.reset(seed=7, options={"offset": (0.004, 0.0)})[0], env.step((0.0, 0.0))[0]
    for b, a in zip(before, after, strict=True):
        np.testing.assert_array_equal(b, a)


PRESETS = ["friction", "ft300", "grasp-offset", "grasp-random", "grasp-shift", "hex-e", "mini45",
           "panda", "randomized", "real-sensor", "soft-wrist", "tight-0.05", "tight-0.05-chamfer",
           "tight-0.2", "tight-0.2-chamfer", "tilted"]
NO_ARM = importlib.util.find_spec("gymnasium_robotics") is None
CHECKED_PRESETS = [pytest.param(name, marks=pytest.mark.skipif(
    name == "panda" and NO_ARM, reason="the panda preset needs the [arm] extra "
    "(gymnasium-robotics), not installed")) for name in PRESETS]


def test_every_preset_name_resolves_from_package_data(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """A preset name is found in the package's own peg_env/presets/ from any directory, as
    plain files the wheel's package-data glob ships (no symlinks: they break on Windows
    clones and in wheels; configs/ holds none)."""
    from peg_env.config import resolve_config_path

    package_dir = Path(peg_env.__file__).resolve().parent
    glob = "presets/*.yaml"  # pyproject.toml's [tool.setuptools.package-data] for peg_env
    assert f'"{glob}"' in (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    monkeypatch.chdir(tmp_path)  # not the repository root: nothing found via the checkout
    assert preset_names() == PRESETS
    for name in PRESETS:
        path = resolve_config_path(name)
        assert path == package_dir / "presets" / f"{name}.yaml" == PRESETS_DIR / path.name
        assert path.is_file() and not path.is_symlink(), path
        assert path.relative_to(package_dir).match(glob), path
        keys = [line for line in path.read_text(encoding="utf-8").splitlines()
                if line.startswith("  ")]
        assert keys and all("# [" in line for line in keys), name  # a unit on every key
        build_config(name)
    assert not [p.name for p in (ROOT / "configs").iterdir() if p.is_symlink()]


def test_unknown_preset_names_the_available_ones() -> None:
    with pytest.raises(ConfigError, match=r"unknown config preset 'tilt'.*'tilted'"):
        build_config("tilt")
    with pytest.raises(ConfigError, match="config file not found: nothere.yaml"):
        build_config("nothere.yaml")  # a .yaml suffix means a path


def test_cli_accepts_a_preset_name() -> None:
    from typer.testing import CliRunner

    from cli import app

    got = CliRunner().invoke(app, ["config", "--config", "tight-0.05"])
    assert got.exit_code == 0 and "radial_clearance_m: 5.0e-05" in got.output


@pytest.mark.filterwarnings(UNBOUNDED_BOX)
@pytest.mark.parametrize("name", CHECKED_PRESETS)
def test_check_env_passes_on_every_preset(name: str) -> None:
    env = gym.make("PegInHole-v0", config=name)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_distance_to_axis_against_its_closed_form() -> None:
    axis = np.array([np.sin(ALPHA), 0.0, np.cos(ALPHA)])
    normal = np.array([np.cos(ALPHA), 0.0, -np.sin(ALPHA)])  # ⊥ axis
    origin = np.array([0.001, -0.002, 0.0])
    for along, across in ((0.0, 0.0), (-0.005, 0.0003), (0.01, 0.002)):
        point = origin + along * axis + across * normal
        assert distance_to_axis(point, origin, axis) == pytest.approx(across, abs=1e-15)
    vertical = np.array([0.0, 0.0, 1.0])
    assert distance_to_axis(np.array([0.003, 0.004, -0.005]), np.zeros(3), vertical) == 0.005


def test_a_flat_contacts_support_follows_the_grasp_offset_as_the_wrist_stiffens() -> None:
    """A flat face resting on the plate with the hole under it (tip 4 mm off along y), the peg
    3 mm off the sensor axis along x: the support point the wrench gives moves by a share of
    the offset that tends to the whole (the rigid limit, r × F) as the wrist's rotation
    stiffens. Measured: 0.72 at the default 20,000 N·m/rad, 0.96 at 200,000 (bounds 0.6-0.85
    and >= 0.93). Why it matters: the contact filter's support model adds the whole offset
    unless it is fitted with `ContactFilterModel(grasp_gain=True)`."""
    shares = []
    for stiffness in (20000.0, 200000.0):
        moved = []
        for grasp in ((0.0, 0.0), (0.003, 0.0)):
            env = PegInHoleEnv(build_config(mode="hover", grasp_offset_m=list(grasp),
                                            rotational_stiffness_nm_per_rad=stiffness))
            env.reset(seed=0, options={"offset": (0.0, 0.004)})
            obs, *_ = env.step(np.zeros(2))
            wrench = np.asarray(obs[:6], dtype=float)
            moved.append((-wrench[4] - PEG_LENGTH_M * wrench[0]) / wrench[2])
            env.close()
        shares.append((moved[1] - moved[0]) / 0.003)
    assert 0.6 < shares[0] < 0.85
    assert shares[1] >= 0.93
