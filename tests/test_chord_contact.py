"""The chord contact (`ContactFilter(chord_share=...)`): a face resting across the hole's edge
touches on the chord between the rim's two crossings of the edge, and the filter may read its
support anywhere on that chord. Checked against the geometry's closed forms: the chord's ends
lie on both circles, the slid support is the nearest point of the segment, and the mixture
costs a point contact at most log(1 - share)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from learners.policies.contact_filter import ContactFilter, ContactFilterModel, Geometry, Prior
from learners.policies.contact_filter.belief import _nearest_on_chord
from learners.policies.contact_filter.geometry import LeverTable, contact_model
from learners.policies.contact_filter.measurement import Reading
from peg_env.config import build_config

MODEL = Path(__file__).resolve().parents[1] / "results" / "contact_filter" / "model_nominal.json"


def _crossing_cases(n: int = 400, seed: int = 0):
    config = build_config("randomized")
    geometry = Geometry.from_config(config)
    rng = np.random.default_rng(seed)
    big_r, hole_r = geometry.peg_radius_m, geometry.hole_radius_m
    d = rng.uniform(abs(hole_r - big_r) + 1e-4, big_r + hole_r - 1e-4, n)
    angle = rng.uniform(0, 2 * np.pi, n)
    u = d[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    hole_tilt = rng.normal(0, 0.01, (n, 2))
    grasp_tilt = rng.normal(0, 0.01, (n, 2))
    levers = LeverTable(big_r, hole_r)
    return config, geometry, u, contact_model(u, hole_tilt, grasp_tilt, geometry, levers)


def test_the_chords_ends_lie_on_the_rim_and_on_the_holes_edge() -> None:
    """Each chord end is on the face's rim (|p| = R) and on the hole's edge (|p + u| = R_h,
    the hole's centre at -u from the tip), and a crossing contact's point is one of them."""
    _, geometry, u, p = _crossing_cases()
    for end in (0, 1):
        ends = p.chord[:, end]
        assert np.allclose(np.hypot(*ends.T), geometry.peg_radius_m, rtol=0, atol=1e-12)
        assert np.allclose(np.hypot(*(ends + u).T), geometry.hole_radius_m, rtol=0, atol=1e-12)
    assert 0 < p.crossing.sum() < len(u)  # both kinds of contact occur in the draw
    at_end = np.min(np.hypot(*(p.point[:, None, :] - p.chord).transpose(2, 0, 1)), axis=1)
    assert np.all(at_end[p.crossing] < 1e-12)


def test_the_slid_support_is_the_segments_nearest_point() -> None:
    """`_nearest_on_chord` puts each crossing contact's support on its chord (between the
    ends), no farther from the measured support than any other point of the chord, and leaves
    every other contact's support as it was."""
    _, _, u, p = _crossing_cases()
    rng = np.random.default_rng(1)
    support = p.point + rng.normal(0, 1e-4, p.point.shape)  # a shift, as the grasp puts it
    measured = rng.normal(0, 0.004, 2)
    beta = np.zeros(len(u))
    near, length = _nearest_on_chord(support, measured, p, beta)
    off = ~p.crossing
    assert np.array_equal(near[off], support[off]) and np.all(length[off] == 0)
    rest = support - p.point
    a, b = p.chord[:, 0] + rest, p.chord[:, 1] + rest
    for t in np.linspace(0, 1, 21):
        other = a + t * (b - a)
        assert np.all(np.hypot(*(measured - near).T)[p.crossing]
                      <= np.hypot(*(measured - other).T)[p.crossing] + 1e-15)
    assert np.allclose(length[p.crossing], np.hypot(*(b - a).T)[p.crossing])


@pytest.mark.parametrize("share", [0.05, 0.2])
def test_the_mixture_costs_a_point_contact_at_most_its_share(share: float) -> None:
    """A support read at the predicted crossing point scores at least log(1 - share) below the
    point model alone; one read mid-chord scores more than under the point model alone; a
    hypothesis whose contact is not a crossing scores as under the point model."""
    config = build_config("randomized")
    model = ContactFilterModel.load(MODEL)
    prior = Prior.for_config(config)
    x = prior.sample(2000, np.random.default_rng(2))[0]
    filters = [ContactFilter(model, config, prior, 10, np.random.default_rng(0),
                             chord_share=s) for s in (0.0, share)]
    u = filters[0].tip_over_hole(x)
    p = contact_model(u, x[:, 2:4], x[:, 4:6], filters[0].geometry, filters[0].levers, x[:, 8])
    i = int(np.flatnonzero(p.crossing & ~p.fits)[0])
    one = x[i:i + 1]
    mid = p.chord[i].mean(axis=0)
    for measured, cheaper in ((p.point[i], True), (mid, False)):
        reading = Reading(np.zeros(2), 0.0, np.asarray(measured), False, 5.0)
        point, mixed = (float(f._reading_loglik(one, reading)[0]) for f in filters)
        both = [f._reading_loglik(x, reading) for f in filters]
        assert np.allclose(both[0][~p.crossing], both[1][~p.crossing], rtol=0, atol=1e-9)
        if cheaper:
            assert mixed >= point + np.log1p(-share) - 1e-9 and mixed < point
        else:
            assert mixed > point + 1.0


def test_a_hole_past_the_starts_clamp_is_reached_after_a_regrasp() -> None:
    """Randomized, the table's episode 24 (seed 0): a corner start (|o| = 13.2 mm) whose
    re-grasp puts the tip a further 3.3 mm off, so the hole lies 16.4 mm from the start, more
    than the capture radius past the 14 mm clamp around the start: clamped there (as the
    rocking-rescan policy is, which finds the hole to 0.1 mm and runs out of probes) no move
    can insert. With `reach_past_start` (contact-filter-chord) the move is kept, the
    posterior's mean error putting the commanded pose within the limit, and the peg inserts
    (measured: 6 probes)."""
    from learners.evaluation.evaluate import ProtocolConfig, protocol_episodes, run_episode
    from learners.policies.core import make_policy
    from peg_env.env import PegInHoleEnv

    config = build_config("randomized", mode="hover", observe_pose=True, tilt_action=True)
    seed, options = protocol_episodes("known-location", 200, 0, ProtocolConfig())[24]
    env = PegInHoleEnv(config)
    _, info = env.reset(seed=seed, options=options or None)
    hole_from_start = np.hypot(*(np.asarray(info["offset"]) + env._tip_shift
                                 - env._taught_shift))
    clamp = config.episode.divergence_limit_m - 1e-3
    assert hole_from_start - clamp > Geometry.from_config(config).capture_radius_m
    policy = make_policy("contact-filter-chord", ContactFilterModel.load(MODEL), config)
    record = run_episode(env, policy, "known-location", 24, seed, options)
    assert record.success, record.failure
