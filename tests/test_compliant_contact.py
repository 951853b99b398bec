"""The compliant contact model (`ContactFilterModel(compliant=True)`, issue 20): a soft wrist
turns the peg's face under the contact's moment, and the contact model says where it rests.

What would make these fail:
- the closed form: the support point is the projection of s / c onto the convex hull of the
  face's support region, which must be the least of the spring's energy plus the contact
  force's work (checked against a numerical minimisation); rigid (c -> 0) it is the rigid
  model's point; a face the wrist lays flat rests where the moments balance (p = s / c);
- the physics: on the env's soft wrist, 22 mm from the hole, a grasp tilted 0.002 rad
  rests on its rim and its contact falls by the turn (measured 15.9 µm at 5 N·m/rad, model
  16.7 µm with the lateral springs' k_x L²; 20 µm without any turn);
- the filter: a compliant model needs a prior over the compliance, the particles carry it,
  and a model file keeps the option.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from learners.models.wrench_features import centre_of_pressure
from learners.policies.contact_filter import ContactFilter, ContactFilterModel, Geometry, Prior
from learners.policies.contact_filter.belief import COMPLIANCE
from learners.policies.contact_filter.geometry import (
    LeverTable,
    compliant_support,
    contact_model,
)
from learners.policies.contact_filter.measurement import contact_turn_stiffness_nm_per_rad
from peg_env.config import build_config
from peg_env.env import PegInHoleEnv

MODEL = Path(__file__).resolve().parents[1] / "results" / "contact_filter" / "model_nominal.json"
GEOMETRY = Geometry(0.010, 0.011, 0.050, 0.001)
LEVERS = LeverTable(GEOMETRY.peg_radius_m, GEOMETRY.hole_radius_m)


def _support_function(phi: np.ndarray, u: np.ndarray) -> float:
    """max φ·r over the face's disc outside the hole (the hole's centre at -u), sampled."""
    radius = np.sqrt(np.linspace(0.0, 1.0, 400))[:, None] * GEOMETRY.peg_radius_m
    angle = np.linspace(0.0, 2 * np.pi, 720, endpoint=False)[None, :]
    r = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=-1).reshape(-1, 2)
    # the rim itself, densely (where the maximum often is)
    rim = GEOMETRY.peg_radius_m * np.stack([np.cos(np.linspace(0, 2 * np.pi, 20000)),
                                             np.sin(np.linspace(0, 2 * np.pi, 20000))], 1)
    r = np.vstack([r, rim])
    outside = np.hypot(*(r + u).T) >= GEOMETRY.hole_radius_m
    return float(np.max(r[outside] @ phi))


@pytest.mark.parametrize("case", range(6))
def test_the_projection_is_the_least_energy_rest(case: int) -> None:
    """½ |θ|² / c + max_r (s − θ)·r is least at θ = c p (the energy over k F)."""
    rng = np.random.default_rng(case)
    u = rng.uniform(-0.012, 0.012, 2)
    while np.hypot(*u) < 0.002:
        u = rng.uniform(-0.012, 0.012, 2)
    s = rng.normal(0.0, 0.01, 2)
    c = float(rng.uniform(0.1, 1.0))

    def energy(theta: np.ndarray) -> float:
        return 0.5 * float(theta @ theta) / c + _support_function(s - theta, u)

    p, value, slope, _ = compliant_support(s[None], np.array([c]), u[None], GEOMETRY)
    theta = c * p[0]
    best = min((minimize(energy, x0, method="Nelder-Mead",
                         options={"xatol": 1e-8, "fatol": 1e-12, "maxiter": 4000})
                for x0 in (np.zeros(2), theta, s)), key=lambda r: r.fun)
    assert energy(theta) <= best.fun + 2e-8  # nothing rests lower than the projection
    assert value[0] == pytest.approx(float((s - theta) @ p[0]), abs=1e-12)
    assert slope[0] == pytest.approx(float(np.hypot(*(s - theta))), abs=1e-12)


def test_a_stiff_wrist_keeps_the_rigid_contact() -> None:
    rng = np.random.default_rng(3)
    u = rng.uniform(-0.014, 0.014, (200, 2))
    a, g = rng.normal(0, 0.02, (200, 2)), rng.normal(0, 0.02, (200, 2))
    rigid = contact_model(u, a, g, GEOMETRY, LEVERS)
    stiff = contact_model(u, a, g, GEOMETRY, LEVERS, compliance=np.full(200, 1e-9))
    touch = ~rigid.fits
    np.testing.assert_allclose(stiff.point[touch], rigid.point[touch], atol=1e-7)
    np.testing.assert_allclose(stiff.height[touch], rigid.height[touch], atol=1e-9)
    np.testing.assert_array_equal(stiff.fits, rigid.fits)


def test_a_face_laid_flat_rests_where_the_moments_balance() -> None:
    """Far from the hole, a slope s the wrist can take out (|s| / c within the face) turns the
    face flat (slope 0) and it presses at p = s / c: k θ = F p with θ = s."""
    u = np.array([[0.025, 0.0]])
    s = np.array([[0.0006, -0.0008]])
    c = np.array([0.2])
    prediction = contact_model(u, np.zeros((1, 2)), s, GEOMETRY, LEVERS, compliance=c)
    gradient = s[0] * np.tan(np.hypot(*s[0])) / np.hypot(*s[0])  # the tilt's slope
    np.testing.assert_allclose(prediction.point[0], gradient / c[0], atol=1e-15)
    assert prediction.slope[0] == pytest.approx(0.0, abs=1e-15)
    assert prediction.height[0] == pytest.approx(0.0, abs=1e-15)  # flat on the plate


def _rest(stiffness: float) -> tuple[np.ndarray, float]:
    config = build_config(mode="hover", grasp_tilt_rad=0.002, grasp_tilt_direction_rad=0.0,
                          rotational_stiffness_nm_per_rad=stiffness, observe_pose=True,
                          divergence_limit_m=0.03)
    env = PegInHoleEnv(config)
    env.reset(seed=0, options={"offset": (0.0, 0.022)})
    obs, *_ = env.step(np.zeros(2))
    wrench = np.asarray(obs[:6], dtype=float)
    support = centre_of_pressure(wrench, config.geometry.peg_length_m)[0]
    return support, float(obs[-1])


def test_a_soft_wrist_rests_on_its_rim_lowered_by_the_turn() -> None:
    """The env's soft wrist (5 N·m/rad) against its stiff one, 22 mm from the hole, the grasp
    tilted 0.002 rad toward +x: the contact stays on the rim (the lateral springs hold the
    turn to c = F / (k + k_x L²)) and falls by R (|s| − |φ|), where a turn of F / k alone
    would lay the face flat at 2 mm."""
    config = build_config(rotational_stiffness_nm_per_rad=5.0)
    turn = contact_turn_stiffness_nm_per_rad(config)
    assert turn == pytest.approx(10000.0 * 0.05 ** 2)
    (soft_support, soft_z), (_, stiff_z) = _rest(5.0), _rest(20000.0)
    shift = -0.05 * np.sin(0.002)  # the tilted axis puts the tip off the sensor's
    force = 5.0
    u = np.array([[0.0, 0.022]])
    s = np.array([[0.002, 0.0]])
    soft = contact_model(u, np.zeros((1, 2)), s, GEOMETRY, LEVERS,
                         compliance=np.array([force / (5.0 + turn)]))
    rigid = contact_model(u, np.zeros((1, 2)), s, GEOMETRY, LEVERS)
    assert soft.point[0, 0] == pytest.approx(GEOMETRY.peg_radius_m)  # on the rim
    assert soft_support[0] - shift == pytest.approx(GEOMETRY.peg_radius_m, abs=7e-4)
    predicted_drop = rigid.height[0] - soft.height[0]
    measured_drop = stiff_z - soft_z
    assert measured_drop == pytest.approx(predicted_drop, rel=0.2)
    assert predicted_drop < 0.9 * rigid.height[0]  # the turn is there: not the rigid rest


def test_the_prior_draws_a_compliance_for_soft_wrists_only() -> None:
    config = build_config()
    prior = Prior.for_config(config, compliant=True)
    assert prior.width == 11
    x, free = prior.sample(4000, np.random.default_rng(0))
    soft = x[:, 8] > 0.5
    lo, hi = prior.compliance
    assert np.all(x[~soft, COMPLIANCE] == 0) and not free[~soft, COMPLIANCE].any()
    assert np.all((x[soft, COMPLIANCE] >= lo) & (x[soft, COMPLIANCE] <= hi))
    assert free[soft, COMPLIANCE].all()
    assert np.isfinite(prior.log_density(x, free)).all()
    # the randomized preset's 5-100 N·m/rad, widened by the margin, about the contact
    turn = contact_turn_stiffness_nm_per_rad(config)
    assert hi == pytest.approx(1 / (5.0 / 1.5 + turn))
    assert Prior.for_config(config).width == 10


def test_a_compliant_model_needs_a_compliant_prior_and_keeps_its_option() -> None:
    config = build_config()
    rigid = ContactFilterModel.load(MODEL)
    assert not rigid.compliant_contact_  # a file without the key reads as rigid
    model = ContactFilterModel.from_dict({**rigid.to_dict(), "compliant_contact_": True})
    assert model.compliant_contact_
    assert ContactFilterModel.from_dict(model.to_dict()).compliant_contact_
    with pytest.raises(ValueError, match="compliant contact model needs a prior"):
        ContactFilter(model, config, Prior.for_config(config), 10, np.random.default_rng(0))
    filt = ContactFilter(model, config, Prior.for_config(config, compliant=True), 50,
                         np.random.default_rng(0))
    assert filt.particles.shape == (50, 11)
