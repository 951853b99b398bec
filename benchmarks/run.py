"""Probe throughput against MuJoCo's own limit, collection and training cost, a soak.

Each figure is measured side by side in one run (these machines are shared and noisy) and the
medians of repeated runs are written to results/BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _nstep_rate(m: mujoco.MjModel, d: mujoco.MjData, repeats: int, steps: int) -> float:
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        mujoco.mj_step(m, d, nstep=steps)
        rates.append(steps / (time.perf_counter() - start))
    return statistics.median(rates)


def raw_step_rate(repeats: int, steps: int = 5000) -> dict[str, float]:
    """mj_step in C (nstep), no Python in the loop: with the peg resting on the rim, and in
    free space at the hover pose. A probe spends part of its steps descending out of contact,
    so the limit for one probe weights the two rates by its own share of contact ticks."""
    from peg_env.diagnostics import run_probe
    from peg_env.env import PegInHoleEnv

    env = PegInHoleEnv(mode="hover")
    m, d = env.physics.model, env.physics.data
    env.reset(seed=0, options={"offset": (0.004, 0.0)})
    free = _nstep_rate(m, d, repeats, steps // 5)
    result = run_probe(env, (0.004, 0.0), record=True)
    contacts = d.ncon
    contact = _nstep_rate(m, d, repeats, steps)
    assert result.trace is not None
    share = float(np.mean(result.trace["tip_z_m"] <= 1e-6))  # peg down on the surface
    steps_per_probe = result.duration_s / env.config.wrist.timestep_s
    seconds_per_probe = steps_per_probe * (share / contact + (1 - share) / free)
    return {"steps_per_s": contact, "free_steps_per_s": free, "contacts": contacts,
            "contact_share": share, "steps_per_probe": steps_per_probe,
            "limit_steps_per_s": steps_per_probe / seconds_per_probe,
            "ideal_probes_per_s": 1.0 / seconds_per_probe}


def env_probe_rate(repeats: int, probes: int = 40) -> dict[str, float]:
    """Probes through env.reset + env.step (the whole Python control loop)."""
    from peg_env.env import PegInHoleEnv

    env = PegInHoleEnv(mode="hover")
    rng = np.random.default_rng(0)
    offsets = rng.uniform(-0.01, 0.01, size=(probes, 2))
    rates, step_rates = [], []
    for _ in range(repeats):
        sim = 0.0
        start = time.perf_counter()
        for off in offsets:
            env.reset(seed=0, options={"offset": off})
            _, _, _, _, info = env.step([0.0, 0.0])
            sim += info["sim_time"]
        wall = time.perf_counter() - start
        rates.append(probes / wall)
        step_rates.append(sim / env.config.wrist.timestep_s / wall)
    return {"probes_per_s": statistics.median(rates),
            "steps_per_s": statistics.median(step_rates)}


def _timed_subprocess(args: list[str]) -> tuple[float, float]:
    """Wall time (s) and peak RSS (MB) of the largest process of a command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    start = time.perf_counter()
    subprocess.run(args, cwd=ROOT, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    peak = max(before, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024
    return wall, peak


def collect_and_train(probes: int, repeats: int, tmp: Path) -> dict[str, dict[str, float]]:
    pih = [sys.executable, "-c", "from cli import app; app()"]
    out: dict[str, dict[str, float]] = {}
    for workers in (1, 2):
        walls, peaks = [], []
        for r in range(repeats):
            data = tmp / f"probes_w{workers}_{r}.npz"
            wall, peak = _timed_subprocess(pih + ["collect", "--out", str(data), "--n",
                                                  str(probes), "--workers", str(workers),
                                                  "--overwrite"])
            walls.append(wall)
            peaks.append(peak)
        out[f"collect_w{workers}"] = {"wall_s": statistics.median(walls),
                                      "probes_per_s": probes / statistics.median(walls),
                                      "peak_rss_mb": max(peaks)}
    walls, peaks = [], []
    for r in range(repeats):
        wall, peak = _timed_subprocess(pih + ["train", "--data", str(tmp / "probes_w2_0.npz"),
                                              "--out", str(tmp / f"model_{r}.npz")])
        walls.append(wall)
        peaks.append(peak)
    out["train"] = {"wall_s": statistics.median(walls), "peak_rss_mb": max(peaks)}
    return out


def soak(probes: int, report_every: int) -> list[dict[str, float]]:
    """Many probes on one env: throughput and memory per block of probes."""
    from peg_env.env import PegInHoleEnv

    env = PegInHoleEnv(mode="hover")
    rng = np.random.default_rng(1)
    rows = []
    start = time.perf_counter()
    for i in range(probes):
        env.reset(seed=i, options={"offset": rng.uniform(-0.01, 0.01, 2)})
        env.step([0.0, 0.0])
        if (i + 1) % report_every == 0:
            now = time.perf_counter()
            rows.append({"probes": i + 1, "probes_per_s": report_every / (now - start),
                         "rss_mb": _rss_mb()})
            start = now
    return rows


def write_report(path: Path, raw: dict, env: dict, costs: dict, soak_rows: list,
                 args: argparse.Namespace) -> None:
    ratio = env["steps_per_s"] / raw["limit_steps_per_s"]
    lines = [
        "# Benchmarks",
        "",
        f"Command: `python -m benchmarks --repeats {args.repeats} --probes {args.probes} "
        f"--soak {args.soak}`",
        f"Machine: {platform.platform()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, MuJoCo {mujoco.__version__}, numpy {np.__version__}.",
        f"Medians of {args.repeats} runs; all figures from one run, side by side.",
        "",
        "## Probe throughput against MuJoCo's own limit",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| raw `mj_step` rate in contact ({raw['contacts']} contacts, nstep in C) | "
        f"{raw['steps_per_s']:.0f} steps/s |",
        f"| raw `mj_step` rate in free space | {raw['free_steps_per_s']:.0f} steps/s |",
        f"| physics steps of one converged probe (share in contact) | "
        f"{raw['steps_per_probe']:.0f} ({raw['contact_share']:.0%}) |",
        f"| limit for that mix of steps | {raw['limit_steps_per_s']:.0f} steps/s |",
        f"| ideal probes/s (limit) | {raw['ideal_probes_per_s']:.2f} |",
        f"| env.reset + env.step probes/s | {env['probes_per_s']:.2f} |",
        f"| env physics steps/s | {env['steps_per_s']:.0f} |",
        f"| ratio env / raw limit | {ratio:.0%} (target ≥ 60 %) |",
        "",
        f"## Collection and training ({args.probes} probes)",
        "",
        "| job | wall time s | probes/s | peak RSS MB (largest process) |",
        "|---|---|---|---|",
    ]
    for key in ("collect_w1", "collect_w2"):
        c = costs[key]
        lines.append(f"| `pih collect --workers {key[-1]}` | {c['wall_s']:.1f} | "
                     f"{c['probes_per_s']:.1f} | {c['peak_rss_mb']:.0f} |")
    t = costs["train"]
    lines += [f"| `pih train` (4 GP models) | {t['wall_s']:.1f} | – | {t['peak_rss_mb']:.0f} |",
              "", f"## Soak ({args.soak} probes on one env)", "",
              "| probes done | probes/s in block | RSS MB |", "|---|---|---|"]
    lines += [f"| {r['probes']} | {r['probes_per_s']:.2f} | {r['rss_mb']:.1f} |"
              for r in soak_rows]
    if soak_rows:
        rates = [r["probes_per_s"] for r in soak_rows]
        growth = soak_rows[-1]["rss_mb"] - soak_rows[0]["rss_mb"]
        lines += ["", f"Throughput spread over the soak: {min(rates):.2f}–{max(rates):.2f} "
                      f"probes/s; RSS change first to last block: {growth:+.1f} MB."]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3, help="runs per figure (median)")
    parser.add_argument("--probes", type=int, default=1200, help="probes for collect/train")
    parser.add_argument("--soak", type=int, default=10000, help="probes in the soak")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "BENCHMARKS.md")
    args = parser.parse_args(argv)
    print("raw step rate ...", flush=True)
    raw = raw_step_rate(max(5, args.repeats))
    print(raw, flush=True)
    print("env probe rate ...", flush=True)
    env = env_probe_rate(max(5, args.repeats))
    print(env, flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        print("collect and train ...", flush=True)
        costs = collect_and_train(args.probes, args.repeats, Path(tmp))
    print(costs, flush=True)
    print("soak ...", flush=True)
    rows = soak(args.soak, max(1, args.soak // 10))
    write_report(args.out, raw, env, costs, rows, args)
    print(f"wrote {args.out}")
