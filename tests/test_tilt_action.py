"""The tilt action (`episode.tilt_action`, issue 20): a rocking probe, the flange turned about
the nominal tip before the descent, against its closed form; and the env with the key off, or
with a level tilt, bit-identical to the env without it.

What would make these fail, and the measured margins (this machine, MuJoCo 3.x):
- a face tilted by θ = 2° whose lowest edge point lies on the plate rests on that point, so the
  tip centre sits R·sin θ = 349 µm above where a level probe leaves it: measured 347 µm, 0.5 %
  (bound 5 %). With the lowest edge point over the hole it is 155 µm lower (bound: 100 µm).
- the tool point stays where the lateral action puts it: the tip centre of the tilted probe lies
  within 0.4 µm of the level probe's, x y (bound 20 µm).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from peg_env.config import ConfigError, build_config
from peg_env.env import PegInHoleEnv

THETA = np.radians(2.0)
START = (0.0, 0.013)  # the tip 13 mm from the hole along +y: the face overhangs it by 7 mm


def _env(**overrides: object) -> PegInHoleEnv:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return PegInHoleEnv(mode="hover", **overrides)


def _lowest_edge_toward(azimuth_rad: float) -> tuple[float, float]:
    """The (rx, ry) that lowers the face's edge point at `azimuth_rad` by R sin θ."""
    return -THETA * np.sin(azimuth_rad), THETA * np.cos(azimuth_rad)


def _probe(tilt: tuple[float, float]) -> tuple[np.ndarray, dict]:
    env = _env(tilt_action=True)
    env.reset(seed=0, options={"offset": START})
    obs, _, terminated, truncated, info = env.step((0.0, 0.0, *tilt))
    assert not (terminated or truncated) and info["converged"]
    return env.physics.peg_tip_xyz(), info


def test_level_tilt_and_the_key_off_are_bit_identical() -> None:
    plain, tilting = _env(), _env(tilt_action=True)
    assert plain.action_space.shape == (2,) and tilting.action_space.shape == (4,)
    a, _ = plain.reset(seed=3)
    b, _ = tilting.reset(seed=3)
    assert np.array_equal(a, b)
    for move in [(0.0, 0.0), (0.003, -0.002), (-0.001, 0.0)]:
        a, ra, *_, ia = plain.step(move)
        b, rb, *_, ib = tilting.step((*move, 0.0, 0.0))
        assert np.array_equal(a, b) and ra == rb
        assert np.array_equal(ia["offset"], ib["offset"])
        assert ia["sim_time"] == ib["sim_time"]


def test_a_tilted_face_rests_on_its_lowest_edge_point() -> None:
    level, _ = _probe((0.0, 0.0))
    away, _ = _probe(_lowest_edge_toward(np.pi / 2))  # the edge point at 23 mm from the hole
    toward, _ = _probe(_lowest_edge_toward(-np.pi / 2))  # at 3 mm: over the hole
    rise = 0.010 * np.sin(THETA)  # R sin θ: the tip centre above the lowest edge point
    assert away[2] - level[2] == pytest.approx(rise, rel=0.05)
    assert away[2] - toward[2] > 1e-4  # the edge point over the hole drops into it


def test_the_tool_point_stays_where_the_lateral_action_puts_it() -> None:
    level, level_info = _probe((0.0, 0.0))
    for azimuth in (0.0, np.pi / 2, 2.5):
        tip, info = _probe(_lowest_edge_toward(azimuth))
        assert np.allclose(tip[:2], level[:2], atol=2e-5)
        assert np.array_equal(info["offset"], level_info["offset"])


def test_bad_tilt_actions_are_refused_or_clipped() -> None:
    env = _env(tilt_action=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="4 entries"):
        env.step((0.0, 0.0))
    *_, info = env.step((0.0, 0.0, 0.2, 0.0))
    assert info["action_clipped"]
    with pytest.raises(ConfigError, match="tilt_action"):
        build_config("panda", tilt_action=True)
