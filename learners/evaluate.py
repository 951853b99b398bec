"""`pih evaluate`: run policies under the paper's protocols and summarise honestly.

Protocols (paper, "Performance of the ML-based Controller", Table II):
- `known-location`: hole at its nominal position, estimation error U[-R, R]^2
  (paper: 80 trials; LfD+SL 79/80, LfD 0/80).
- `moving-hole`: hole positions drawn uniformly in a 12 cm × 10 cm region, the estimate from a
  camera error model biased in one direction plus Gaussian noise (paper: 50 trials; 48/50 vs
  0/50). Bias and noise are `ProtocolConfig` fields; `configs/protocols.yaml` documents the
  defaults and an edited copy can be passed with `pih evaluate --protocols`.

Reported per policy: success with a Wilson 95 % interval, probes per success, simulated time to
insertion (from the end of the approach), peak contact force, and failures by reason.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from peg_env.atomic_io import write_text_atomic
from peg_env.env import PegInHoleEnv

PROTOCOLS = ("known-location", "moving-hole")


@dataclass(frozen=True)
class ProtocolConfig:
    """Error models of the two protocols (SI units)."""

    known_location_episodes: int = 80  # count, paper: 80 trials
    moving_hole_episodes: int = 50  # count, paper: 50 hole positions
    region_x_m: float = 0.12  # m, width of the region the hole is moved in (paper: 12 cm)
    region_y_m: float = 0.10  # m, depth of that region (paper: 10 cm)
    camera_bias_m: tuple[float, float] = (0.004, -0.003)  # m, systematic camera error x, y
    camera_noise_std_m: float = 0.0015  # m, random camera error per axis (Gaussian)

    @classmethod
    def from_yaml(cls, path: str | Path) -> ProtocolConfig:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
        unknown = set(data) - {f for f in cls.__dataclass_fields__}
        if unknown:
            raise ValueError(f"{path}: unknown protocol keys {sorted(unknown)}")
        if "camera_bias_m" in data:
            data["camera_bias_m"] = tuple(float(v) for v in data["camera_bias_m"])
        return cls(**data)


@dataclass
class EpisodeRecord:
    """What happened in one episode; times in s, forces in N, positions in m."""

    policy: str
    protocol: str
    episode: int
    seed: int
    success: bool
    probes: int
    time_to_insertion_s: float | None
    episode_time_s: float
    peak_force_n: float
    failure: str | None
    initial_offset_m: list[float] = field(default_factory=list)
    hole_xy_m: list[float] = field(default_factory=list)


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (95 % by default)."""
    if trials <= 0:
        raise ValueError("trials must be > 0")
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must lie in [0, {trials}], got {successes}")
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def protocol_episodes(protocol: str, n: int, seed: int,
                      config: ProtocolConfig) -> list[tuple[int, dict[str, Any]]]:
    """(reset seed, reset options) per episode; the same list for every policy."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}; expected one of {PROTOCOLS}")
    rng = np.random.default_rng(seed)
    seeds = rng.integers(0, 2**31 - 1, size=n)
    episodes = []
    for i in range(n):
        if protocol == "known-location":
            episodes.append((int(seeds[i]), {}))  # the env draws U[-R, R]^2 from the seed
        else:
            hole = rng.uniform([-config.region_x_m / 2, -config.region_y_m / 2],
                               [config.region_x_m / 2, config.region_y_m / 2])
            error = np.array(config.camera_bias_m) + rng.normal(0, config.camera_noise_std_m, 2)
            episodes.append((int(seeds[i]), {"hole_xy": hole, "offset": error}))
    return episodes


def run_episode(env: PegInHoleEnv, policy: Any, protocol: str, episode: int, seed: int,
                options: dict[str, Any]) -> EpisodeRecord:
    """One episode: the policy's own loop if it has one (spiral search), else act/step."""
    obs, info = env.reset(seed=seed, options=options or None)
    initial = [float(v) for v in info["offset"]]
    approach_time = info["approach_time"]
    if hasattr(policy, "run_episode"):
        info = policy.run_episode(env, obs, info)
    else:
        policy.reset()
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.act(obs, info))
            done = terminated or truncated
    elapsed = info["sim_time"] - approach_time
    return EpisodeRecord(
        policy=policy.name, protocol=protocol, episode=episode, seed=seed,
        success=bool(info["inserted"]), probes=int(info["probes"]),
        time_to_insertion_s=elapsed if info["inserted"] else None, episode_time_s=elapsed,
        peak_force_n=float(info["peak_force"]), failure=info["failure"],
        initial_offset_m=initial, hole_xy_m=[float(v) for v in info["hole_xy"]])


def evaluate(make_env: Callable[[], PegInHoleEnv], policy: Any, protocol: str, episodes: int,
             seed: int, config: ProtocolConfig | None = None,
             progress: Callable[[int, int], None] | None = None) -> list[EpisodeRecord]:
    config = config or ProtocolConfig()
    env = make_env()
    records = []
    plan = protocol_episodes(protocol, episodes, seed, config)
    for i, (episode_seed, options) in enumerate(plan):
        records.append(run_episode(env, policy, protocol, i, episode_seed, options))
        if progress:
            progress(i + 1, episodes)
    env.close()
    return records


def summarize(records: list[EpisodeRecord]) -> dict[str, Any]:
    """Success with its Wilson interval, probe counts, times, forces, failure reasons."""
    if not records:
        raise ValueError("no episodes to summarise")
    n = len(records)
    wins = [r for r in records if r.success]
    k = len(wins)
    lo, hi = wilson_interval(k, n)
    probes = np.array([r.probes for r in wins], dtype=float)
    times = np.array([r.time_to_insertion_s for r in wins], dtype=float)
    forces = np.array([r.peak_force_n for r in records])
    failures = Counter(r.failure for r in records if not r.success)
    return {
        "policy": records[0].policy, "protocol": records[0].protocol,
        "episodes": n, "successes": k, "success_rate": k / n, "wilson95": [lo, hi],
        "probes_per_success": _stats(probes),
        "time_to_insertion_s": _stats(times),
        "peak_force_n": {"mean": float(forces.mean()), "max": float(forces.max())},
        "failures": {str(key): v for key, v in sorted(failures.items(), key=str)},
    }


def _stats(values: np.ndarray) -> dict[str, float | None]:
    if values.size == 0:
        return {"mean": None, "median": None, "max": None}
    return {"mean": float(values.mean()), "median": float(np.median(values)),
            "max": float(values.max())}


def _fmt(value: float | None, spec: str) -> str:
    return "–" if value is None else format(value, spec)


def markdown_table(summaries: list[dict[str, Any]]) -> str:
    head = ("| protocol | policy | success | Wilson 95 % | probes/success mean (median, max) | "
            "time to insertion s mean (median) | peak force N mean (max) | failures |\n"
            "|---|---|---|---|---|---|---|---|\n")
    rows = []
    for s in summaries:
        p, t, f = s["probes_per_success"], s["time_to_insertion_s"], s["peak_force_n"]
        failures = ", ".join(f"{k}: {v}" for k, v in s["failures"].items()) or "none"
        rows.append(
            f"| {s['protocol']} | {s['policy']} | {s['successes']}/{s['episodes']} | "
            f"[{s['wilson95'][0]:.2f}, {s['wilson95'][1]:.2f}] | "
            f"{_fmt(p['mean'], '.2f')} ({_fmt(p['median'], '.0f')}, {_fmt(p['max'], '.0f')}) | "
            f"{_fmt(t['mean'], '.2f')} ({_fmt(t['median'], '.2f')}) | "
            f"{f['mean']:.2f} ({f['max']:.2f}) | {failures} |")
    return head + "\n".join(rows) + "\n"


def write_results(summaries: list[dict[str, Any]], records: list[EpisodeRecord],
                  json_path: str | Path, md_path: str | Path, header: str = "") -> None:
    """JSON (summaries plus every episode) and a Markdown table, each written atomically."""
    payload = {"summaries": summaries, "episodes": [asdict(r) for r in records]}
    write_text_atomic(json_path, json.dumps(payload, indent=1))
    write_text_atomic(md_path, header + markdown_table(summaries))
