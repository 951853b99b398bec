"""The DMP approach in the env: it lands where the fast 'hover' mode starts, without contact."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from peg_env.approach import SHIPPED_DEMONSTRATION
from peg_env.demonstration import load_demonstration
from peg_env.env import PegInHoleEnv


def test_shipped_demonstration_is_curved_and_ends_above_the_hole() -> None:
    demo = load_demonstration(SHIPPED_DEMONSTRATION)
    env = PegInHoleEnv(mode="hover")
    assert np.allclose(demo.goal, [0.0, 0.0, env.hover_z], atol=1e-6)
    chord = demo.goal - demo.start
    progress = (demo.positions - demo.start) @ chord / (chord @ chord)
    off_chord = demo.positions - demo.start - np.outer(progress, chord)
    assert np.linalg.norm(off_chord, axis=1).max() > 0.1 * np.linalg.norm(chord)  # not a line


@pytest.mark.parametrize("offset", [(0.004, -0.002), (0.0, 0.0)])
def test_dmp_and_hover_modes_reach_the_same_probe_start(offset: tuple) -> None:
    results = {}
    for mode in ("dmp", "hover"):
        env = PegInHoleEnv(mode=mode)
        obs0, info0 = env.reset(seed=0, options={"offset": offset})
        pose = env.physics.flange_pose()
        obs, _, terminated, _, info = env.step([0.0, 0.0])
        results[mode] = (pose, obs, terminated, info0)
    (pose_d, obs_d, term_d, info_d), (pose_h, obs_h, term_h, _) = results["dmp"], results["hover"]
    assert np.allclose(pose_d, pose_h, atol=1e-6)
    assert term_d == term_h
    assert np.allclose(obs_d, obs_h, atol=2e-3)
    assert info_d["approach_contacts"] == 0 and info_d["approach_time"] > 1.0


def test_randomised_start_still_lands_at_hover() -> None:
    env = PegInHoleEnv(start_jitter_m=0.03)
    for seed in range(3):
        env.reset(seed=seed, options={"offset": (0.002, 0.003)})
        assert np.allclose(env.physics.flange_pose()[:3], [0.002, 0.003, env.hover_z],
                           atol=1e-6)


def test_malformed_user_demonstration_is_rejected(tmp_path: Path) -> None:
    bad = tmp_path / "demo.csv"
    bad.write_text("t,x,y\n0,0,0\n", encoding="utf-8")
    with pytest.raises(ValueError, match="z"):
        PegInHoleEnv(demonstration=str(bad))
