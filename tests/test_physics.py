"""Physics sanity of the MuJoCo scene against closed forms and geometry.

Tolerances:
- GAC steady force: 3 % (the issue's bound); the probe stops once the window spread is below
  0.02 N, which leaves < 0.5 % of residual error, the rest is contact/wrist dynamics.
- Mirror symmetry: the scene is exactly mirror-symmetric (48 wedges, a multiple of 4), but
  MuJoCo's convex collider places the contact points of mirrored poses in a different order
  and the solver splits the load over them slightly differently. Measured worst case:
  1.2e-3 N·m at offset (9.5, 9.5) mm, 3e-4 N·m elsewhere; forces agree to 1e-4 N. We allow
  0.02 N (the convergence tolerance) on forces and 3 % of Fz·R (1.5e-3 N·m) on moments, which
  is under 5 % of the moment range the learners see (up to 0.05 N·m).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from peg_env.diagnostics import capture_radius_m, resting_penetration_m, run_probe
from peg_env.env import PegInHoleEnv

BLOCKED = (0.004, 0.0)  # m: on the rim, far from the hole's edge


@pytest.mark.parametrize(("v", "gamma", "k_a"), list(itertools.product(
    [0.01, 0.02, 0.03], [0.3, 0.5, 0.65], [1e-3, 2e-3, 4e-3])))
def test_gac_converged_force_matches_closed_form(v: float, gamma: float, k_a: float) -> None:
    env = PegInHoleEnv(approach_speed_m_per_s=v, gamma=gamma, accommodation_gain_m_per_n_s=k_a)
    result = run_probe(env, BLOCKED)
    assert result.converged and not result.inserted
    assert result.wrench[2] == pytest.approx(v * (1 - gamma) / k_a, rel=0.03)


def test_stiffness_follower_force_keeps_growing(env: PegInHoleEnv) -> None:
    result = run_probe(env, BLOCKED, controller="stiffness", duration_s=1.5, record=True)
    trace = result.trace
    fz = trace["wrench"][:, 2]
    t = trace["time_s"]
    in_contact = fz > 1.0
    samples = [fz[in_contact & (t >= s)][0] for s in (0.5, 1.0, 1.5 - 0.01)]
    assert samples[0] < samples[1] < samples[2]
    gac = env.config.gac
    assert samples[2] > 5 * gac.approach_speed_m_per_s * (1 - gac.gamma) / \
        gac.accommodation_gain_m_per_n_s


def test_aligned_peg_inserts_in_one_probe(env: PegInHoleEnv) -> None:
    env.reset(seed=0, options={"offset": (0.0, 0.0)})
    _, reward, terminated, truncated, info = env.step([0.0, 0.0])
    assert terminated and not truncated and info["inserted"] and info["probes"] == 1
    assert reward == pytest.approx(1.0 - env.config.episode.probe_cost)
    assert env.physics.peg_tip_z() <= -env.config.episode.insertion_depth_m


@pytest.mark.parametrize("offset", [(0.003, 0.0), (0.0, -0.003), (0.0021, 0.0021)])
def test_three_mm_offset_does_not_insert(env: PegInHoleEnv, offset: tuple) -> None:
    env.reset(seed=0, options={"offset": offset})
    _, _, terminated, _, info = env.step([0.0, 0.0])
    assert not terminated and info["converged"]
    assert env.physics.peg_tip_z() > -1e-4  # resting on the top surface


def test_correction_after_contact_inserts(env: PegInHoleEnv) -> None:
    env.reset(seed=0, options={"offset": (0.003, -0.002)})
    _, _, terminated, _, _ = env.step([0.0, 0.0])
    assert not terminated
    _, _, terminated, _, info = env.step([-0.003, 0.002])
    assert terminated and info["probes"] == 2 and np.allclose(info["offset"], 0.0, atol=1e-12)


MIRROR_X = np.array([-1, 1, 1, 1, -1, -1])
MIRROR_Y = np.array([1, -1, 1, -1, 1, -1])


@pytest.mark.parametrize("offset", [(0.002, 0.001), (0.004, 0.003), (0.007, -0.005),
                                    (0.0095, 0.0095), (0.0015, 0.0)])
def test_mirrored_offset_gives_mirrored_wrench(env: PegInHoleEnv, offset: tuple) -> None:
    dx, dy = offset
    base = run_probe(env, (dx, dy)).wrench
    mirror_x = run_probe(env, (-dx, dy)).wrench
    mirror_y = run_probe(env, (dx, -dy)).wrench
    moment_tol = 0.03 * base[2] * env.config.geometry.peg_radius_m
    for mirrored, flip in ((mirror_x, MIRROR_X), (mirror_y, MIRROR_Y)):
        diff = np.abs(base - flip * mirrored)
        assert np.all(diff[:3] <= 0.02), diff
        assert np.all(diff[3:] <= moment_tol), diff
    # the mirrors are not trivially satisfied: the moments that flip are well away from zero
    if abs(dx) > 0.001 and np.hypot(dx, dy) < 0.009:
        assert abs(base[4]) > 3 * moment_tol


def test_moment_points_the_way_to_the_hole(env: PegInHoleEnv) -> None:
    """Peg at +x of the hole rests on the rim at +x: the surface push gives My < 0."""
    assert run_probe(env, (0.004, 0.0)).wrench[4] < 0
    assert run_probe(env, (0.0, 0.004)).wrench[3] > 0


def test_resting_penetration_below_a_tenth_of_a_millimetre(env: PegInHoleEnv) -> None:
    for offset in [(0.002, 0.0), (0.006, 0.004), (0.0099, -0.0099)]:
        measured = resting_penetration_m(env, offset)
        assert measured["converged"] and measured["contacts"] > 0
        assert measured["penetration_m"] < 1e-4, measured


def test_capture_radius_matches_clearance(env: PegInHoleEnv) -> None:
    clearance = env.config.geometry.radial_clearance_m
    for direction in (0.0, np.pi / 4, np.pi / 2 + 0.1):
        radius = capture_radius_m(env, direction)
        assert abs(radius - clearance) < 3e-4, (direction, radius)


def test_chamfer_widens_the_capture_radius() -> None:
    """A 1 mm, 45° chamfer lets the peg slide in from further out, but not from the chamfer's
    full width: the 5 N probe force cannot push the 10 N/mm lateral wrist spring 1 mm aside."""
    env = PegInHoleEnv(chamfer_m=0.001)
    radius = capture_radius_m(env, 0.0, upper_m=0.004)
    clearance = env.config.geometry.radial_clearance_m
    assert clearance + 2e-4 < radius < clearance + env.config.geometry.chamfer_m


def test_ring_polygon_stays_within_25_um_of_the_circle() -> None:
    from peg_env.config import PegInHoleConfig
    from peg_env.scene import polygon_radius_error_m

    g = PegInHoleConfig().geometry
    assert polygon_radius_error_m(g.hole_radius_m, g.ring_segments) < 25e-6
    assert polygon_radius_error_m(g.hole_radius_m, 40) > 25e-6  # why N >= 48


# Offsets of the nominal 1,200-probe collection (seed 0) whose probes kept the most lateral
# force; the sliver is a few µm wide, so they are given to full precision.
LANDING_ARTEFACT_OFFSETS = [(-0.009180529521276107, -0.009669447289429419),
                            (0.007377085886946388, 0.0026813995869488655),
                            (-0.004112724849522405, -0.0016016233759484997)]


def test_a_contact_margin_removes_the_landing_artefact() -> None:
    """At these offsets the peg's face lands across a seam between two convex wall wedges at
    the bore's edge; with no margin, the first contact tick resolves that few-µm sliver with a
    horizontal normal (tangential to the rim, 3-8 µm deep), kicks the peg sideways and friction
    freezes 0.08-0.09 N of lateral force, and shifts the moments by up to 3.6 mN·m (1.8 % of
    1,193 nominal probes keep more than 0.03 N). A flat face on a flat plate has no such force.
    With a 5 µm margin per geom the contact forms before the parts overlap, so the normal is
    the plate's and the lateral force that of a clean landing (< 2 mN): the default. (2.5 µm
    left 3 of 83 random nominal probes above 30 mN; 5 and 10 µm none, max 1.1 and 6.8 mN.)"""
    from peg_env.config import build_config

    lateral = {}
    for margin in (0.0, 5e-6):
        env = PegInHoleEnv(build_config({}, approach__mode="hover", contact__margin_m=margin))
        results = [run_probe(env, offset) for offset in LANDING_ARTEFACT_OFFSETS]
        env.close()
        assert all(r.converged and not r.inserted for r in results)
        lateral[margin] = [float(np.hypot(*r.wrench[:2])) for r in results]
    assert max(lateral[0.0]) > 0.05, lateral  # the artefact, measured without the margin
    assert max(lateral[5e-6]) < 2e-3, lateral


def test_a_contact_margin_holds_the_parts_twice_it_apart() -> None:
    """MuJoCo adds the two geoms' margins, so a pair is in contact, and pushed apart, from a
    distance of 2×margin: the converged peg rests 2×margin higher than without a margin (the
    same GAC force on the same contact stiffness, so the same penetration). This is the price
    of the landing artefact's fix: the wall and plate are 2×5 µm thicker to the peg."""
    from peg_env.config import build_config

    heights, depths = {}, {}
    for margin in (0.0, 5e-6, 1e-5):
        env = PegInHoleEnv(build_config({}, approach__mode="hover", contact__margin_m=margin))
        result = run_probe(env, (0.004, 0.0))
        assert result.converged and not result.inserted
        heights[margin] = env.prober.physics.peg_tip_z()
        depths[margin] = env.physics.max_penetration_m()  # measured from the 2×margin shell
        env.close()
    for margin in (5e-6, 1e-5):
        assert heights[margin] - heights[0.0] == pytest.approx(2 * margin, abs=5e-7), heights
        assert depths[margin] == pytest.approx(depths[0.0], rel=0.05), depths
    assert depths[0.0] > 1e-8, depths  # the soft contact does sink in (about 34 nm)
