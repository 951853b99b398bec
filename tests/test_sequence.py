"""The contact filter (learners/policies/contact_filter/, issue 20): its contact model against the
geometry, determinism under a seed, and an end-to-end case a one-wrench reader fails.

What would make these fail, and the measured margins (this machine, MuJoCo 3.x):
- contact model: a tilted face's support point is its lowest rim point (exact), a flat face
  rests at the height of the plate under its axis, and a peg within the clearance fits.
- determinism: the same seed gives the same actions, bit for bit.
- contact-filter-guarded's mechanisms: from corner starts the divergence guard keeps at most
  RISK_PLAUSIBLE of its plausible set past the limit, and the true offset stays inside it in 5
  of the 6 cases; a found hole is
  probed, not stepped around; a re-check restart never lowers the best history likelihood;
  contact-filter-cautious pulls a move that fails the full check back along its segment;
  contact-filter-ramped's guard follows its ramp in the number of readings.
- end to end, a hole tilted a fixed 2° (toward 40°), the same 6 episodes for both: the contact
  filter inserts 6/6 (bound >= 5), the closed form reading one wrench (analytic) 2/6 (bound
  <= 3), and issue 20's contact-filter-calibrated 6/6 against its own one-wrench reading's 2/6
  (the same bounds). The rates at scale are the sweep's, not this test's:
  results/CONTACT_FILTER_TABLE.md
  (the tilted preset, 200 episodes) and results/CONTACT_FILTER_ABLATION.md (one wrench at a
  time). The filter's model is the committed fit of the recipe (pih fit-filter, 1,200
  probes), results/contact_filter/model_nominal.json.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from learners.models.wrench_features import centre_of_pressure
from learners.policies.analytic import AnalyticPolicy
from learners.policies.contact_filter import (
    RAMP_HOLD_READINGS,
    RISK_PLAUSIBLE,
    RISK_POSTERIOR,
    SHRINK_SHARES,
    ContactFilter,
    ContactFilterModel,
    ContactFilterPolicy,
    Geometry,
    LeverTable,
    Prior,
    Reading,
    contact_model,
    support_sensor_std_m,
)
from learners.policies.contact_filter.measurement import (
    LEVER_FLOOR_M,
    direction_log_density,
    fit_grasp_gain,
    fit_grasp_spread,
    fit_support_spread,
)
from peg_env.config import build_config
from peg_env.env import PegInHoleEnv

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "results" / "contact_filter" / "model_nominal.json"
TILT = {"hole_tilt_rad": float(np.radians(2.0)), "hole_tilt_direction_rad": 0.7}
END_TO_END_EPISODES = 6
END_TO_END_FILTER_MIN = 5  # measured 6: see the module docstring
END_TO_END_ONE_WRENCH_MAX = 3  # measured 2
ROCK_SEPARATION_NATS = 20.0  # the truth's rocking history over its mirror's (measured 31)


def _geometry() -> Geometry:
    return Geometry(0.010, 0.011, 0.050, 0.001)


def test_contact_model_point_and_flat_and_fit() -> None:
    geo = _geometry()
    levers = LeverTable(geo.peg_radius_m, geo.hole_radius_m)
    far = np.array([[0.0, 0.03]])  # face entirely off the hole
    tilt = np.array([[0.03, 0.0]])  # hole leaning toward +x: its surface rises toward -x
    p = contact_model(far, tilt, np.zeros((1, 2)), geo, levers)
    np.testing.assert_allclose(p.point, [[-geo.peg_radius_m, 0.0]], atol=1e-12)
    np.testing.assert_allclose(p.height, [geo.peg_radius_m * np.tan(0.03)], rtol=1e-9)
    flat = contact_model(far, np.zeros((1, 2)), np.zeros((1, 2)), geo, levers)
    np.testing.assert_allclose(flat.height, [0.0], atol=1e-15)
    inside = contact_model(np.array([[0.0005, 0.0]]), tilt, np.zeros((1, 2)), geo, levers)
    assert inside.fits[0]


CORNERS = [(corner, tilt) for corner in ([0.0095, 0.009], [-0.0098, 0.0092], [0.0099, -0.0097])
           for tilt in (0.0, 2.0)]


def _corner_move(corner: list[float], tilt_deg: float, **options: Any
                 ) -> tuple[ContactFilter, np.ndarray, np.ndarray, float]:
    """A guarded filter after one noise-free reading from `corner` (m) on a plate tilted
    `tilt_deg` (toward 2 rad): the filter, the true state, its chosen move and the safe
    radius (0.5 mm inside the divergence limit)."""
    model = ContactFilterModel.load(MODEL)
    config = build_config(mode="hover", observe_pose=True)
    safe = config.episode.divergence_limit_m - 5e-4
    tilt = float(np.radians(tilt_deg))
    truth = np.zeros((1, 10))
    truth[0, 0:2] = corner
    truth[0, 2:4] = tilt * np.array([np.cos(2.0), np.sin(2.0)])
    f = ContactFilter(model, config, Prior.for_config(config), 1000,
                      np.random.default_rng(3), guard=True, half_steps=True, **options)
    height, support, _ = f.predict(truth, np.zeros(2))
    f.update(Reading(np.zeros(2), float(height[0]), support[0], False, 5.0))
    return f, truth, f.best_target(40, True, safe), safe


@pytest.mark.parametrize("corner, tilt_deg", CORNERS)
def test_divergence_guard_keeps_its_share_of_the_plausible_set(corner: list[float],
                                                               tilt_deg: float) -> None:
    """From a corner of the error square (|o| 13-14 mm: a 1-2 mm wrong move crosses the
    15 mm limit), on a flat and a 2° tilted plate: the chosen move takes at most
    RISK_PLAUSIBLE of the plausible set past the safe radius, the reported risk is that of
    the set it was measured on, and a fresh set (other nuisances drawn) agrees within 0.05."""
    f, _, target, safe = _corner_move(corner, tilt_deg)
    offsets, w = f.last_plausible
    assert abs(w.sum() - 1.0) < 1e-9  # the set is never empty after one reading
    risk = float(w @ (np.hypot(*(offsets + target).T) > safe))
    assert risk <= RISK_PLAUSIBLE, risk
    assert f.last_risks[1] == risk, (f.last_risks, risk)
    offsets, w = f.plausible_offsets()
    assert float(w @ (np.hypot(*(offsets + target).T) > safe)) <= RISK_PLAUSIBLE + 0.05


@pytest.mark.parametrize("corner", [[0.0095, 0.009], [-0.0098, 0.0092]])
def test_shrunk_move_passes_the_full_check_on_its_segment(corner: list[float]) -> None:
    """contact-filter-cautious's check (`shrink`), from a corner of a flat plate with a strict
    guard (0.5 % of the plausible set): the unshrunk choice takes more than that past the safe
    radius (measured: 0.75 % and 1.8 %), so the move is pulled back along the segment from
    the tip's place (the reset pose) to it, by one of SHRINK_SHARES below 1, to a move that
    takes at most RISK_POSTERIOR of the weighted particles and 0.5 % of the plausible set past;
    `last_risks` are that move's."""
    strict = 0.005
    plain, _, unshrunk, safe = _corner_move(corner, 0.0, risk_plausible=strict)
    f, _, target, _ = _corner_move(corner, 0.0, risk_plausible=strict, shrink=True)
    np.testing.assert_array_equal(plain.particles, f.particles)  # same draws up to the choice
    assert plain.last_risks[1] > strict, plain.last_risks
    share = float(np.hypot(*target) / np.hypot(*unshrunk))
    np.testing.assert_allclose(target, share * unshrunk, atol=1e-12)
    assert share < 1.0 and min(abs(share - s) for s in SHRINK_SHARES) < 1e-9, share
    offsets, w = f.last_plausible
    risk_post = float(f.weights() @ (np.hypot(*(f.particles[:, 0:2] + target).T) > safe))
    risk_set = float(w @ (np.hypot(*(offsets + target).T) > safe))
    assert f.last_risks == (risk_post, risk_set)
    assert risk_post <= RISK_POSTERIOR and risk_set <= strict, (risk_post, risk_set)


def test_loosening_guard_follows_its_ramp() -> None:
    """contact-filter-ramped's guard (`risk_plausible_final`): the share a move may take past
    the limit is `risk_plausible` up to RAMP_HOLD_READINGS readings, then linear in the
    readings to `risk_plausible_final` for the last probe (max_probes - 1 readings), and held
    there; without the option it is `risk_plausible` throughout; bad shares are refused."""
    f, *_ = _corner_move([0.0095, 0.009], 0.0, risk_plausible=0.02,
                         risk_plausible_final=0.25)
    plain, *_ = _corner_move([0.0095, 0.009], 0.0, risk_plausible=0.02)
    last = f.config.episode.max_probes - 1
    first = f.readings[0]
    for k in range(1, 12):
        f.readings = plain.readings = [first] * k
        ramp = min(max((k - RAMP_HOLD_READINGS) / (last - RAMP_HOLD_READINGS), 0.0), 1.0)
        assert f.guard_limit() == pytest.approx(0.02 + 0.23 * ramp, abs=1e-15), k
        assert plain.guard_limit() == 0.02
    f.readings = [first] * 6  # half-way along the ramp of the paper's 10 probes
    assert f.guard_limit() == pytest.approx(0.135)
    with pytest.raises(ValueError, match="needs guard=True"):
        ContactFilter(f.model, f.config, f.prior, 10, np.random.default_rng(0),
                      risk_plausible_final=0.25)
    with pytest.raises(ValueError, match=r"in \[0, 1\]"):
        ContactFilter(f.model, f.config, f.prior, 10, np.random.default_rng(0), guard=True,
                      risk_plausible_final=1.5)


def test_corner_starts_mostly_stay_inside_the_limit() -> None:
    """The true offset after the first move stays inside the 15 mm limit in at least 5 of the
    6 corner cases. Measured: 5 of 6 with either fit; the one out is a tilted corner whose
    true offset is among the share the guard allows past (fit 1: [-9.8, 9.2] mm, 16.2 mm out,
    in a plausible set of 50 draws; fit 2: [9.5, 9.0] mm, 15.04 mm). Not a test of the
    guard alone: without it these six moves are the same."""
    limit = build_config().episode.divergence_limit_m
    inside = 0
    for corner, tilt_deg in CORNERS:
        _, truth, target, _ = _corner_move(corner, tilt_deg)
        inside += int(np.hypot(*(truth[0, 0:2] + target)) < limit)
    assert inside >= 5, inside


def _support_spread(config_name: str | None, seeds: int = 12) -> tuple[float, float]:
    """The measured per-axis std of the support point over `seeds` converged probes at one
    offset (only the sensor's noise differs between them), and the mean Fz (N)."""
    config = build_config(config_name, mode="hover", pose_repeatability_m=0.0)
    env = PegInHoleEnv(config)
    supports, forces = [], []
    for seed in range(seeds):
        env.reset(seed=seed, options={"offset": (0.004, -0.002)})
        obs, *_ = env.step(np.zeros(2))
        supports.append(centre_of_pressure(obs[:6], config.geometry.peg_length_m)[0])
        forces.append(float(obs[2]))
    env.close()
    spread = np.asarray(supports) - np.mean(supports, axis=0)
    return float(np.sqrt(np.mean(spread ** 2))), float(np.mean(forces))


def test_the_support_spread_the_filter_adds_is_the_sensors() -> None:
    """The window-mean closed form `support_sensor_std_m` against 12 real-sensor (FT 300)
    probes at one offset (std of 24 values: about 15 % sampling error; measured 0.366 mm against
    0.368 mm, and 0.402 mm over 40 probes),
    and exactly zero spread on the noise-free sensor; a refitted model adds that share to its
    own, an older model (total spread) is used as it was."""
    measured, force = _support_spread("real-sensor")
    predicted = float(support_sensor_std_m(build_config("real-sensor"), force))
    assert predicted == pytest.approx(0.365e-3, rel=0.02)  # FT 300 at 5 N: 0.37 mm
    assert measured == pytest.approx(predicted, rel=0.35), (measured, predicted)
    assert _support_spread(None, seeds=3)[0] < 1e-9  # the default, noise-free sensor
    model = ContactFilterModel.load(MODEL)
    clean, noisy = build_config(), build_config("real-sensor")
    if model.support_std_excludes_sensor_:
        assert model.support_std_m(clean, 5.0) == model.support_std_m_
        assert model.support_std_m(noisy, 5.0) == pytest.approx(
            np.hypot(model.support_std_m_, support_sensor_std_m(noisy, 5.0)))
    old = ContactFilterModel.from_dict({**model.to_dict(), "support_std_excludes_sensor_": False})
    assert old.support_std_m(noisy, 5.0) == old.support_std_m(clean, 5.0) == model.support_std_m_


def test_the_fit_takes_the_training_sensors_share_out_of_the_support_spread() -> None:
    """Residual sizes drawn Rayleigh with per-axis σ = hypot(0.25 mm, sensor 0.37 mm): the
    fitted own spread is 0.25 mm (within 3 % on 20,000 draws); with no sensor share it is the
    Rayleigh median estimate, as the fit was before the sensor was modelled."""
    rng = np.random.default_rng(0)
    own, sensor = 0.25e-3, np.full(20000, 0.37e-3)
    error = np.hypot(*rng.normal(0.0, np.hypot(own, sensor[0]), (2, 20000)))
    sigma, outliers, _ = fit_support_spread(error, sensor, 4.0, 0.02)
    assert sigma == pytest.approx(own, rel=0.03) and outliers < 0.01
    sigma, _, _ = fit_support_spread(error, np.zeros_like(sensor), 4.0, 0.02)
    assert sigma == pytest.approx(float(np.median(error)) / np.sqrt(2 * np.log(2)), rel=1e-12)


def test_the_direction_term_reads_the_models_own_error_under_sensor_noise() -> None:
    """Supports of 0.5-5 mm whose direction errs by a von Mises of κ = 300 (the model's own),
    read through 0.37 mm of sensor noise per axis (the FT 300 at 5 N): the likelihood over
    the fit's grid of κ peaks at 300, not at the smaller κ the noisy directions alone
    suggest; and with no noise the term's concentration is κ itself."""
    rng = np.random.default_rng(1)
    n, noise = 1500, 0.37e-3
    size = rng.uniform(0.5e-3, 5e-3, n)
    angle = rng.uniform(-np.pi, np.pi, n)
    predicted = size[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    turned = angle + rng.vonmises(0.0, 300.0, n)
    measured = size[:, None] * np.column_stack([np.cos(turned), np.sin(turned)])
    measured += rng.normal(0.0, noise, (n, 2))
    grid = (30.0, 100.0, 300.0, 1000.0, 3000.0)
    scores = [sum(float(direction_log_density(m, p[None], noise, k, 0.0)[0])
                  for m, p in zip(measured, predicted, strict=True)) for k in grid]
    assert grid[int(np.argmax(scores))] == 300.0, scores
    one = np.array([[0.002, 0.0]])
    at = direction_log_density(np.array([0.002, 0.0]), one, 0.0, 300.0, 0.0)[0]
    off = direction_log_density(np.array([0.002 * np.cos(0.1), 0.002 * np.sin(0.1)]), one,
                                0.0, 300.0, 0.0)[0]
    assert at - off == pytest.approx(300.0 * (1 - np.cos(0.1)), rel=1e-9)


def test_a_clear_reading_gives_its_direction_at_its_own_precision() -> None:
    """`measured_size`: a clean 0.08 mm support (a soft wrist 8 mm off the hole, measured)
    read against a hypothesis that predicts the right direction but a size of 1 µm (the lever
    floor) has the concentration of an 0.08 mm support less the noise's share: through 5 µm
    of noise, k = 1/(1/κ + σ²/(|m|² - 2σ²)); without the option the 1 µm prediction reads
    almost nothing. A hypothesis predicting no support reads no direction either way."""
    kappa, noise = 1000.0, 5e-6
    measured = np.array([8e-5, 0.0])
    turn = 0.2
    tiny = np.array([[1e-6 * np.cos(turn), 1e-6 * np.sin(turn)]])
    size = np.sqrt(8e-5 ** 2 - 2 * noise ** 2)
    k = 1.0 / (1.0 / kappa + noise ** 2 / size ** 2)
    aligned = np.array([[1e-6, 0.0]])
    gap = (direction_log_density(measured, aligned, noise, kappa, 0.0, True)[0]
           - direction_log_density(measured, tiny, noise, kappa, 0.0, True)[0])
    assert gap == pytest.approx(k * (1 - np.cos(turn)), rel=1e-9)
    old = (direction_log_density(measured, aligned, noise, kappa, 0.0)[0]
           - direction_log_density(measured, tiny, noise, kappa, 0.0)[0])
    assert abs(old) < 0.01 * gap
    none = np.zeros((1, 2))
    assert direction_log_density(measured, none, noise, kappa, 0.0, True)[0] == (
        pytest.approx(-np.log(2 * np.pi)))


@pytest.mark.parametrize("angle", [0.3, 2.0])
def test_a_soft_wrist_points_its_small_support_along_the_offset(angle: float) -> None:
    """Why fit 3 reads a flat contact's direction at the reading's precision: on a clean
    sensor a soft wrist (20 N·m/rad) resting 8 mm off the hole, where the fitted soft lever
    is 9 µm (0 from 8.1 mm), reads its support clearly along the offset (measured 0.080 /
    0.094 mm along, 0.003 / 0.005 mm across at these two directions; bounds: > 0.04 mm,
    across < 0.2 along)."""
    env = PegInHoleEnv(config="soft-wrist", mode="hover")
    unit = np.array([np.cos(angle), np.sin(angle)])
    env.reset(seed=0, options={"offset": tuple(0.008 * unit)})
    obs, *_ = env.step(np.zeros(2))
    support = centre_of_pressure(np.asarray(obs[:6], dtype=float)[None], 0.05)[0]
    along = float(support @ unit)
    across = float(support[0] * unit[1] - support[1] * unit[0])
    assert along > 4e-5 and abs(across) < 0.2 * along, (along, across)
    model = ContactFilterModel.load(MODEL)
    lever = model.levers(Geometry.from_config(build_config()))
    # the fitted soft lever there is a tenth of it (9 µm): its size says little, its direction
    # much
    assert lever(np.array([0.008]), np.array([1.0]))[0] < 0.2 * along


def test_the_lever_floor_acts_only_while_the_hole_is_under_the_face() -> None:
    """Fit 3's lever table lifts a fitted 0 to `LEVER_FLOOR_M` for d < R + R_h and leaves
    every other value as fitted; the same lever values read by fit 2's rule are not floored."""
    model = ContactFilterModel.load(MODEL)
    geometry = Geometry.from_config(build_config())
    assert model.direction_reads_measured_size_
    floored = model.levers(geometry)
    model.direction_reads_measured_size_ = False
    plain = model.levers(geometry)
    d = np.linspace(0.0005, 0.03, 400)
    a, b = plain(d), floored(d)
    reach = geometry.peg_radius_m + geometry.hole_radius_m
    np.testing.assert_array_equal(b[d >= reach], a[d >= reach])
    assert np.all(b[d < reach] == np.maximum(a[d < reach], LEVER_FLOOR_M))
    assert np.any(a[d < reach] == 0.0)  # the fitted table has zeros the floor lifts


def test_a_fit_2_file_reads_directions_as_it_was_fitted() -> None:
    """A model file without fit 3's key (every fit-2 file) loads with the rule off, so it
    evaluates as it did; a fit-3 model keeps the key through to_dict and from_dict."""
    values = ContactFilterModel.load(MODEL).to_dict()
    assert values["direction_reads_measured_size_"] is True
    assert ContactFilterModel.from_dict(values).direction_reads_measured_size_
    del values["direction_reads_measured_size_"]
    old = ContactFilterModel.from_dict(values)
    assert not old.direction_reads_measured_size_ and "direction_reads_measured_size_" not in (
        old.to_dict())
    assert ContactFilterModel().reading_direction  # fit 3 is the default


def test_the_fit_finds_how_a_flat_contacts_spread_grows_with_the_grasp_offset() -> None:
    """Flat-contact residuals drawn with per-axis σ = hypot(0.2 mm, c g) plus the FT 300's
    0.37 mm, c = 0.1 on the stiff wrist and 0.6 on the soft one, g uniform over 0-4 mm: the
    fit recovers σ0 within 15 % and each c within 0.1 on 4,000 draws per wrist; with no
    growth on 90 stiff probes, the stiff share stays exactly 0 (BIC)."""
    rng = np.random.default_rng(2)
    n = 4000
    grasp = rng.uniform(0.0, 4e-3, 2 * n)
    soft = np.arange(2 * n) >= n
    sensor = np.full(2 * n, 0.37e-3)
    per_axis = np.hypot(np.hypot(0.2e-3, np.where(soft, 0.6, 0.1) * grasp), sensor)
    error = np.hypot(*(rng.normal(size=(2, 2 * n)) * per_axis))
    sigma0, (stiff_share, soft_share) = fit_grasp_spread(error, grasp, soft, sensor, 0.01, 0.02)
    assert sigma0 == pytest.approx(0.2e-3, rel=0.15)
    assert stiff_share == pytest.approx(0.1, abs=0.1)
    assert soft_share == pytest.approx(0.6, abs=0.1)
    # no growth on the stiff wrist, 90 probes of it (the recipe's count): BIC keeps its share 0
    few = np.r_[np.arange(90), np.arange(n, 2 * n)]
    flat_stiff = np.where(soft, per_axis, np.hypot(0.2e-3, sensor))
    error = np.hypot(*(rng.normal(size=(2, 2 * n)) * flat_stiff))
    _, (stiff_share, soft_share) = fit_grasp_spread(error[few], grasp[few], soft[few],
                                                    sensor[few], 0.01, 0.02)
    assert stiff_share == 0.0 and soft_share == pytest.approx(0.6, abs=0.1)


def test_a_model_without_the_grasp_share_reads_flat_contacts_as_it_was_fitted() -> None:
    """A model file from before the grasp_spread option (no `flat_grasp_spread_`): a flat
    contact's support spread is the fitted flat one whatever the hypothesis' grasp offset, bit
    for bit; with the share, a soft wrist's spread at a 3 mm offset is hypot(σ_flat, 3 mm c)
    plus the sensor's."""
    config = build_config(mode="hover", observe_pose=True)
    fitted = ContactFilterModel.load(MODEL)
    values = {k: v for k, v in fitted.to_dict().items() if k != "flat_grasp_spread_"}
    old = ContactFilterModel.from_dict(values)
    grasp, soft, flat = np.array([0.0, 3e-3, 3e-3]), np.array([0.0, 0.0, 1.0]), np.ones(3)
    before = np.hypot(old.flat_support_std_m_, support_sensor_std_m(config, 5.0))
    assert np.all(old.support_std_m(config, 5.0, flat, old.flat_grasp_std_m(grasp, soft))
                  == before)
    new = ContactFilterModel.from_dict({**values, "flat_grasp_spread_": [0.2, 0.55]})
    spread = new.support_std_m(config, 5.0, flat, new.flat_grasp_std_m(grasp, soft))
    sensor = support_sensor_std_m(config, 5.0)
    expected = [np.hypot(new.flat_support_std_m_, sensor),
                np.hypot(np.hypot(new.flat_support_std_m_, 0.6e-3), sensor),
                np.hypot(np.hypot(new.flat_support_std_m_, 1.65e-3), sensor)]
    np.testing.assert_allclose(spread, expected, rtol=1e-12)


def test_the_grasp_share_is_off_by_default() -> None:
    """`grasp_spread` is off by default, and the committed fit (fit 3, `pih fit-filter`
    without the option) loads with no share. (Refitting the recipe's 1,200 probes with the
    option off reproduces that file key for key: checked once, 65 s, not run here.)"""
    assert ContactFilterModel().grasp_spread is False
    assert ContactFilterModel.load(MODEL).flat_grasp_spread_ == [0.0, 0.0]


def test_the_grasp_gain_fit_recovers_gains_along_and_across_the_offset() -> None:
    """Synthetic flat contacts whose support moves by 0.9 of the tip's shift along u and 0.7
    across it (stiff wrist), 0.6 and 0.1 (soft): the fit returns those gains; a wrist with no
    flat probes keeps 1, 1; and `support_shift` with the fitted gains gives the residual
    back, with gains 1 the shift itself, bit for bit."""
    rng = np.random.default_rng(3)
    n = 400
    u = rng.uniform(-0.012, 0.012, (n, 2))
    shift = rng.uniform(-0.003, 0.003, (n, 2))
    soft = rng.random(n) < 0.5
    unit = u / np.hypot(*u.T)[:, None]
    along = np.einsum("ij,ij->i", shift, unit)[:, None] * unit
    gains = np.where(soft[:, None, None], [[0.6, 0.1]], [[0.9, 0.7]])[:, 0]
    residual = gains[:, 0:1] * along + gains[:, 1:2] * (shift - along)
    fitted = fit_grasp_gain(residual + rng.normal(0, 2e-5, (n, 2)), shift, u, np.ones(n, bool),
                            soft)
    np.testing.assert_allclose(fitted, [[0.9, 0.7], [0.6, 0.1]], atol=0.02)
    assert fit_grasp_gain(residual, shift, u, np.ones(n, bool), np.zeros(n, bool))[1] == [1.0,
                                                                                         1.0]
    assert ContactFilterModel().grasp_gain is False  # off by default
    model = ContactFilterModel.load(MODEL)
    assert model.grasp_gain_ == [[1.0, 1.0], [1.0, 1.0]]  # a file without the key
    assert np.array_equal(model.support_shift(shift, u, np.ones(n), soft), shift)
    model.grasp_gain_ = fitted
    np.testing.assert_allclose(model.support_shift(shift, u, np.ones(n), soft), residual,
                               atol=1e-4)
    np.testing.assert_array_equal(model.support_shift(shift, u, np.zeros(n), soft), shift)


def _filter_at(truth: np.ndarray, n: int = 500) -> tuple[ContactFilter, Reading]:
    """A filter whose particles all sit at `truth` (1, 10), with that state's noise-free
    reading of a probe at the reset's pose."""
    model = ContactFilterModel.load(MODEL)
    config = build_config(mode="hover", observe_pose=True)
    f = ContactFilter(model, config, Prior.for_config(config), n, np.random.default_rng(5),
                      guard=True, half_steps=True, recheck=True)
    height, support, _ = f.predict(truth, np.zeros(2))
    reading = Reading(np.zeros(2), float(height[0]), support[0], False, 5.0)
    f.readings = [reading]
    f.particles = np.repeat(truth, n, axis=0)
    f.free = np.zeros_like(f.particles, dtype=bool)
    f.loglik = f.history_loglik(f.particles)
    f.logw = np.zeros(n)
    return f, reading


def test_a_found_hole_is_probed_not_stepped_around() -> None:
    """With the hole found (the posterior 0.4 mm per axis about the truth, on a 2° tilt, the
    hole 7.2 mm from the tip), the guard lets the move to it through and no step around the
    tip wins: the target is within 1 mm of the hole (the failure it would show: a guard or
    candidate rule that refuses a found hole and steps around the tip to max_probes, as an
    early version did on episodes, 25/40 tilted development episodes against 38/40; this
    one-reading case does not reproduce that version's failure, it checks the property)."""
    truth = np.zeros((1, 10))
    truth[0, 0:2] = [0.006, -0.004]
    truth[0, 2:4] = [0.03, 0.015]
    f, _ = _filter_at(truth)
    f.particles[:, 0:2] += np.random.default_rng(2).normal(0.0, 4e-4, (len(f.particles), 2))
    f.loglik = f.history_loglik(f.particles)
    safe = f.config.episode.divergence_limit_m - 5e-4
    target = f.best_target(40, True, safe)
    assert np.hypot(*(target + truth[0, 0:2])) < 1e-3, target


def test_a_restart_keeps_the_better_search() -> None:
    """A re-check restart that finds a worse best hypothesis than the particles had (here
    they sit at the true state) is undone: the best history likelihood never falls."""
    truth = np.zeros((1, 10))
    truth[0, 0:2] = [-0.007, 0.003]
    truth[0, 2:4] = [0.02, -0.01]
    f, _ = _filter_at(truth)
    before = float(f.loglik.max())
    f._restart()
    assert f.restarts == 1 and float(f.loglik.max()) >= before - 1e-9


def _episode_actions(policy: ContactFilterPolicy, seed: int, probes: int) -> list[np.ndarray]:
    env = PegInHoleEnv(mode="hover", observe_pose=True, **TILT)
    obs, info = env.reset(seed=seed)
    policy.reset()
    actions = []
    for _ in range(probes):
        action = policy.act(obs, info)
        actions.append(action)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return actions


def test_policy_is_deterministic_under_a_seed() -> None:
    config = build_config(mode="hover", observe_pose=True, **TILT)
    model = ContactFilterModel.load(MODEL)
    first = _episode_actions(ContactFilterPolicy(model, config, seed=3), 11, 3)
    again = _episode_actions(ContactFilterPolicy(model, config, seed=3), 11, 3)
    assert len(first) == len(again) >= 2
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)


def _successes(policy: Any, episodes: int, **env_keys: Any) -> int:
    """Insertions in the fixed-tilt episodes; a policy that learns across episodes hears
    each episode's end, as `evaluate_policies` tells it."""
    env = PegInHoleEnv(mode="hover", observe_pose=True, **TILT, **env_keys)
    wins = 0
    for seed in range(episodes):
        obs, info = env.reset(seed=1000 + seed)
        policy.reset()
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.act(obs, info))
            done = terminated or truncated
        wins += bool(info["inserted"])
        if hasattr(policy, "end_episode"):
            policy.end_episode(bool(info["inserted"]))
    return wins


def test_sequence_beats_one_wrench_on_a_fixed_tilt() -> None:
    config = build_config(mode="hover", observe_pose=True, **TILT)
    model = ContactFilterModel.load(MODEL)
    sequence = _successes(ContactFilterPolicy(model, config), END_TO_END_EPISODES)
    one_wrench = _successes(AnalyticPolicy(), END_TO_END_EPISODES)
    assert sequence >= END_TO_END_FILTER_MIN, sequence
    assert one_wrench <= END_TO_END_ONE_WRENCH_MAX, one_wrench


def test_the_calibrated_policy_beats_its_own_one_wrench_reading_on_a_fixed_tilt() -> None:
    """Issue 20's policy (`contact-filter-calibrated`, rocking probes, so the env takes the
    tilt action) against itself reading the last probe alone, the same 6 episodes: measured
    6/6 against 2/6."""
    from learners.policies.core import CONTACT_FILTER_ABLATION

    config = build_config(mode="hover", observe_pose=True, tilt_action=True, **TILT)
    model = ContactFilterModel.load(MODEL)

    def inserted(name: str) -> int:
        policy = ContactFilterPolicy(model, config, **CONTACT_FILTER_ABLATION[name])
        return _successes(policy, END_TO_END_EPISODES, tilt_action=True)

    assert inserted("contact-filter-calibrated") >= END_TO_END_FILTER_MIN
    assert inserted("contact-filter-calibrated-one-wrench") <= END_TO_END_ONE_WRENCH_MAX


def test_evaluate_switches_the_pose_on_for_the_filter(tmp_path: Path) -> None:
    from learners.evaluation.evaluate import evaluate_policies

    got = evaluate_policies(build_config(mode="hover"), ["contact-filter"], episodes=1,
                            model_path=MODEL, workers=1, results=tmp_path)
    assert got.summaries[0]["episodes"] == 1 and got.records[0].probes >= 1


def test_rocking_probes_tell_a_grasp_offset_from_its_mirror() -> None:
    """13 mm from the hole with a 3 mm grasp offset, a level probe's support is explained as
    well by no offset and the hole on the other side (results/CONTACT_FILTER.md, far starts).
    Four rocking probes (`episode.tilt_action`, 2°) read by the filter's height model: each
    explains the truth above the model's outlier floor (measured: heights within 1.5 µm, 11.5
    nats a reading against a floor of 3.8), and together they put the truth's history at least
    ROCK_SEPARATION_NATS above the mirror's (measured: 31; the mirror misses each rock's height
    by 58-76 µm, the offset's confound, and the outlier floor caps each miss at 7.7 nats)."""
    from learners.policies.contact_filter.measurement import read_probe

    config = build_config("grasp-shift", mode="hover", observe_pose=True, tilt_action=True)
    env = PegInHoleEnv(config)
    obs, info = env.reset(seed=0, options={"offset": (-0.0096, -0.0090)})
    reference = np.asarray(obs[-6:-3], dtype=float)[:2]
    model = ContactFilterModel.load(MODEL)
    filt = ContactFilter(model, config, Prior.for_config(config), 10, np.random.default_rng(0))
    theta, toward = np.radians(2.0), np.arctan2(0.0090, 0.0096)
    for k in range(5):
        tilt = (0.0, 0.0) if k == 0 else (-theta * np.sin(toward + k * np.pi / 2),
                                          theta * np.cos(toward + k * np.pi / 2))
        obs, _, terminated, truncated, info = env.step((0.0, 0.0, *tilt))
        assert not (terminated or truncated)
        filt.readings.append(read_probe(obs, reference, config.geometry.peg_length_m,
                                        tilt=tilt))
    truth = np.zeros((1, 10))
    truth[0, 0:2] = info["offset"]
    truth[0, 6] = 0.003  # the preset's grasp offset along x, present when the pose was taught
    mirror = truth.copy()
    mirror[0, 0] = -truth[0, 0]  # the hole on the other side in x
    mirror[0, 6] = 0.0  # and no grasp offset
    rocks = filt.readings[1:]
    for r in rocks:
        filt.readings = [r]
        assert filt.history_loglik(truth)[0] > np.log(model.outlier_fraction_ / 1e-3) + 1.0
    filt.readings = rocks
    gap = filt.history_loglik(truth)[0] - filt.history_loglik(mirror)[0]
    assert gap > ROCK_SEPARATION_NATS


def test_a_whole_history_search_finds_the_mode_the_first_reading_buried() -> None:
    """13 mm from the hole on the grasp offset's side (grasp-shift, the hole toward -x of the
    offset's +x), a level probe and four 2° rocks. Read one probe at a time, the particles
    lose the truth after the first reading (which prefers the offset's mirror) and their best
    explains the history about 6 nats worse than the truth (measured on 6 particle seeds:
    62.5 against 68.5). The whole-history search (`whole_search`) starts again from a larger
    draw of the prior tempered on all five readings and finds it (measured: best 72.5, the
    best particle's tip within 0.5 mm of the truth's)."""
    from learners.policies.contact_filter.measurement import read_probe

    config = build_config("grasp-shift", mode="hover", observe_pose=True, tilt_action=True)
    env = PegInHoleEnv(config)
    obs, info = env.reset(seed=0, options={"offset": (-0.00859, 0.00618)})
    reference = np.asarray(obs[-6:-3], dtype=float)[:2]
    readings = []
    for azimuth in (None, 45.0, 315.0, 0.0, 270.0):  # the lowest edge point's direction (°)
        a = 0.0 if azimuth is None else np.radians(azimuth)
        tilt = (0.0, 0.0) if azimuth is None else (-np.radians(2.0) * np.sin(a),
                                                  np.radians(2.0) * np.cos(a))
        obs, _, terminated, truncated, info = env.step((0.0, 0.0, *tilt))
        assert not (terminated or truncated)
        readings.append(read_probe(obs, reference, config.geometry.peg_length_m, tilt=tilt))
    truth = np.zeros((1, 10))
    truth[0, 0:2] = info["offset"]
    truth[0, 6] = 0.003
    model = ContactFilterModel.load(MODEL)
    for whole in (False, True):
        filt = ContactFilter(model, config, Prior.for_config(config), 2000,
                             np.random.default_rng(0), whole_search=whole)
        for r in readings:
            filt.update(r)
        best = filt.particles[int(np.argmax(filt.loglik))][None]
        miss = np.hypot(*(filt.tip_over_hole(best)[0] - truth[0, 0:2]))
        gap = filt.loglik.max() - filt.history_loglik(truth)[0]
        if whole:
            assert filt.whole_search_wins >= 1 and gap > 0.0 and miss < 1.5e-3, (gap, miss)
        else:  # the failure the search is for, so that this case keeps testing it
            assert gap < -3.0 and miss > 3e-3, (gap, miss)


@pytest.mark.parametrize("name", ["contact-filter-rocking", "contact-filter-rocking-rescan"])
def test_the_rocking_policy_rocks_from_a_far_start_and_is_deterministic(name: str,
                                                                        tmp_path: Path
                                                                        ) -> None:
    """From a far start on grasp-shift (13 mm, the hole on the offset's side: the mirror case)
    the rocking variant spends a probe on a tilt (its action has 4 entries, the last two the
    tilt), the same under the same seed (with the whole-history search too, which draws from
    the policy's generator); `evaluate_policies` switches `tilt_action` on for it."""
    from learners.evaluation.evaluate import evaluate_policies
    from learners.policies.core import make_policy

    config = build_config("grasp-shift", mode="hover", observe_pose=True, tilt_action=True)
    model = ContactFilterModel.load(MODEL)

    def actions() -> list[np.ndarray]:
        policy = make_policy(name, model, config)
        env = PegInHoleEnv(config)
        obs, info = env.reset(seed=0, options={"offset": (-0.0096, -0.0090)})
        policy.reset()
        out = []
        for _ in range(3):
            out.append(policy.act(obs, info))
            obs, _, terminated, truncated, info = env.step(out[-1])
            if terminated or truncated:
                break
        return out

    first, again = actions(), actions()
    assert all(a.shape == (4,) for a in first)
    assert any(np.any(a[2:] != 0) for a in first)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    got = evaluate_policies(build_config("grasp-shift", mode="hover"),
                            [name, "analytic"], episodes=1,
                            model_path=MODEL, workers=1, results=tmp_path)
    assert [s["episodes"] for s in got.summaries] == [1, 1]
