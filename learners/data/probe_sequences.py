"""Training data of the contact filter (issue 20): short episodes of converged probes with
the robot's pose observed and the privileged labels (tip offset, drawn variant), so that
the probes of one episode share a grasp and a tilt, as at test time."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from peg_env.config import PegInHoleConfig, build_config

POSE_SIZE = 6  # observe_pose: commanded x y z, measured x y z (m)

NUISANCE_KEYS = ("hole_tilt_max_rad", "grasp_tilt_max_rad", "grasp_offset_max_m",
                 "rotational_stiffness_range_nm_per_rad")


def collect_sequences(config: PegInHoleConfig | str, n_probes: int = 1200, seed: int = 0,
                      probes_per_episode: int = 6, near_fraction: float = 0.5,
                      near_std_m: float = 0.002, present: float = 0.5
                      ) -> dict[str, NDArray[np.float64]]:
    """Run `n_probes` converged probes in short episodes of `config` (the randomized preset),
    with the pose observed, and return per probe the wrench (N, N·m), the pose (m), the reset's
    commanded pose, the labels (tip offset over the hole, m) and the drawn variant.

    Why episodes: the probes of one episode share a grasp and a tilt, as at test time. Each nuisance
    (hole tilt, grasp tilt, grasp offset, soft wrist rotation) is drawn from the preset's range with
    probability `present` per episode, else left at zero. Why: a flat face on a flat plate (a
    calibrated cell) is a corner of the preset's draws that uniform draws never reach (at a relative
    tilt of 0.1° the support is already the face's edge point), and the spread of its support, which
    the filter needs, is the simulator's contact, not geometry (and it differs between a stiff wrist
    and one that turns under the moment). Probe positions: half uniform over the error range, half
    near the hole (N(0, `near_std_m`) around it, read from the privileged tip offset), where the
    support moves."""
    from peg_env.env import PegInHoleEnv

    base = build_config(config) if isinstance(config, str) else config
    base = base.replace(observe_pose=True, mode="hover")
    envs: dict[tuple[bool, ...], PegInHoleEnv] = {}
    rng = np.random.default_rng(seed)
    r = base.episode.offset_range_m
    rows: dict[str, list[Any]] = {k: [] for k in ("wrench", "pose", "reference", "tip_offset",
                                                  "variant", "inserted", "converged",
                                                  "episode")}
    episode = 0
    while len(rows["wrench"]) < n_probes:
        pattern = tuple(bool(on) for on in rng.random(len(NUISANCE_KEYS)) < present)
        if pattern not in envs:
            off: dict[str, Any] = {k: (0.0, 0.0) if k.endswith("range_nm_per_rad") else 0.0
                                   for k, on in zip(NUISANCE_KEYS, pattern, strict=True)
                                   if not on}
            envs[pattern] = PegInHoleEnv(base.replace(**off))
        env = envs[pattern]
        obs, info = env.reset(seed=int(rng.integers(2**31 - 1)))
        reference = obs[-POSE_SIZE:-3].astype(float)
        variant = list(env.variant_params().values())
        for _ in range(probes_per_episode):
            if len(rows["wrench"]) >= n_probes:
                break
            if rng.random() < near_fraction:
                move = rng.normal(0.0, near_std_m, 2) - info["tip_offset"]
            else:
                move = rng.uniform(-r, r, 2) - info["offset"]
            move = np.clip(move, -base.episode.max_action_m, base.episode.max_action_m)
            obs, _, terminated, truncated, info = env.step(move)
            rows["wrench"].append(obs[:6].astype(float))
            rows["pose"].append(obs[-POSE_SIZE:].astype(float))
            rows["reference"].append(reference)
            rows["tip_offset"].append(np.asarray(info["tip_offset"], dtype=float))
            rows["variant"].append(variant)
            rows["inserted"].append(bool(info["inserted"]))
            rows["converged"].append(bool(info["converged"]))
            rows["episode"].append(episode)
            if terminated or truncated:
                break
        episode += 1
    for env in envs.values():
        env.close()
    return {k: np.asarray(v) for k, v in rows.items()}
