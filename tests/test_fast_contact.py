"""The "fast" contact model against the "reference" one it stands in for.

The reference is today's scene (peg cylinder on 48 convex wedges); `contact.model = "fast"`
swaps only the hole's colliders (capsule spokes on the wedge boundaries, recessed bore boxes;
see `peg_env/scene.py`). Bounds are the issue's: quasi-static Fz within 1 %, Mx and My within
5 % of the reference sweep's range, capture radius within 0.02 mm, penetration < 0.1 mm, the GAC
closed form within 3 %, identical insertion outcomes. Measured on 40 of the 200 fixed offsets
(the full sweep, capture radii in more directions and a GP cross-test are in
`benchmarks/contact_equivalence.py` -> results/CONTACT_EQUIVALENCE.md). Measured on these 40:
worst moment errors 2.3 % and 2.4 % of the range (bound 5 %), Fz 7e-7, penetration 4.7e-8 m;
capture radii within 6 µm of the reference's.
"""

from __future__ import annotations

import hashlib
import itertools

import numpy as np
import pytest

from peg_env.config import ConfigError, build_config
from peg_env.diagnostics import (
    capture_radius_m,
    equivalence_offsets,
    probe_sweep,
    run_probe,
    wrench_agreement,
)
from peg_env.env import PegInHoleEnv
from peg_env.scene import build_mjcf

# sha256 of build_mjcf(build_config()) at badb577, before contact.model existed
REFERENCE_MJCF_SHA256 = "8e033990a389b8785c587c6a99f689f0f807d3c386961f30020fdf8e7c312f54"
N_OFFSETS = 40


@pytest.fixture(scope="module")
def reference() -> PegInHoleEnv:
    return PegInHoleEnv(mode="hover")


@pytest.fixture(scope="module")
def fast() -> PegInHoleEnv:
    return PegInHoleEnv(mode="hover", model="fast")


@pytest.fixture(scope="module")
def sweeps(reference: PegInHoleEnv, fast: PegInHoleEnv) -> dict:
    offsets = equivalence_offsets()[:N_OFFSETS]
    return {"reference": probe_sweep(reference, offsets), "fast": probe_sweep(fast, offsets)}


def test_reference_scene_is_unchanged(monkeypatch: pytest.MonkeyPatch) -> None:
    """The physics scene, character for character: the MJCF without its drawn-only parts
    (issue 21's sensor, flange, sky and ghosted plate sector) at the margin of then hashes as
    before them."""
    from peg_env import scene

    monkeypatch.setattr(scene, "drawn_parts", lambda config: dict.fromkeys(
        ("visual", "asset", "tool", "cutaway"), ""))
    text = build_mjcf(build_config(contact__margin_m=0.0))  # issue 21 made 5 µm the default
    assert build_config().contact.model == "reference"
    assert hashlib.sha256(text.encode()).hexdigest() == REFERENCE_MJCF_SHA256


def test_unknown_model_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"contact\.model = 'mesh' is invalid: must be one of"):
        build_config(model="mesh")


def test_fast_scene_draws_the_wedges_but_collides_with_spokes() -> None:
    text = build_mjcf(build_config(model="fast"))
    assert text.count('class="hole" contype="0" conaffinity="0"') == 48  # the wedges
    assert text.count('type="capsule"') == 48 and text.count('name="bore') == 48


def test_quasi_static_wrench_matches_reference(sweeps: dict) -> None:
    assert sweeps["reference"]["converged"].all() and sweeps["fast"]["converged"].all()
    agreement = wrench_agreement(sweeps["fast"], sweeps["reference"])
    assert agreement["fz_rel_max"] < 0.01, agreement
    assert agreement["mx_err_of_range"] < 0.05, agreement
    assert agreement["my_err_of_range"] < 0.05, agreement
    assert agreement["outcomes_differ"] == 0, agreement


def test_fast_penetration_below_a_tenth_of_a_millimetre(sweeps: dict) -> None:
    fast = sweeps["fast"]
    assert (fast["contacts"] > 0).all()
    assert fast["penetration_m"].max() < 1e-4


def test_fast_model_needs_fewer_contacts(sweeps: dict) -> None:
    """The point of the model: about half the reference's contacts (each spoke gives the two
    points that the two wedges meeting at its boundary give twice)."""
    ratio = sweeps["fast"]["contacts"].mean() / sweeps["reference"]["contacts"].mean()
    assert 0.4 < ratio < 0.6


@pytest.mark.parametrize("direction", [0.0, np.pi / 2 + 0.1])
def test_capture_radius_matches_reference(reference: PegInHoleEnv, fast: PegInHoleEnv,
                                          direction: float) -> None:
    r_ref = capture_radius_m(reference, direction)
    r_fast = capture_radius_m(fast, direction)
    assert abs(r_fast - r_ref) < 2e-5, (r_ref, r_fast)


def test_insertion_outcomes_match_near_the_capture_radius(reference: PegInHoleEnv,
                                                          fast: PegInHoleEnv) -> None:
    """Offsets just inside and outside the clearance (not within the 15 µm where the two
    models' measured capture radii lie), where a contact model could tip the outcome."""
    for radius, angle in itertools.product([0.0005, 0.00095, 0.00103, 0.0012, 0.002],
                                           [0.0, 0.3, np.pi / 4, 2.0, 3.5, 5.0]):
        offset = (radius * np.cos(angle), radius * np.sin(angle))
        assert run_probe(fast, offset).inserted == run_probe(reference, offset).inserted, offset


@pytest.mark.parametrize(("v", "gamma", "k_a"), list(itertools.product(
    [0.01, 0.02, 0.03], [0.3, 0.5, 0.65], [1e-3, 2e-3, 4e-3])))
def test_fast_gac_converged_force_matches_closed_form(v: float, gamma: float,
                                                      k_a: float) -> None:
    env = PegInHoleEnv(mode="hover", model="fast", approach_speed_m_per_s=v, gamma=gamma,
                       accommodation_gain_m_per_n_s=k_a)
    result = run_probe(env, (0.004, 0.0))
    assert result.converged and not result.inserted
    assert result.wrench[2] == pytest.approx(v * (1 - gamma) / k_a, rel=0.03)


def test_fast_model_refuses_a_chamfer() -> None:
    from peg_env.config import ConfigError, build_config

    with pytest.raises(ConfigError, match="contact.model = 'fast' is invalid"):
        build_config(model="fast", chamfer_m=0.0005)
