"""Probe throughput against MuJoCo's own limit, collection, training and parallel evaluation
cost, a soak, sweep cells per minute on Ray.

Each figure is measured side by side in one run (these machines are shared and noisy) and the
medians of repeated runs are written to `results/BENCHMARKS.md` under the current directory (or
`--out`). `--only` runs some sections (the others are left out of the report).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from peg_env.atomic_io import write_text_atomic

ROOT = Path(__file__).resolve().parents[1]  # where `cli` imports from, for the subprocesses
SECTIONS = ("raw", "env", "collect", "evaluate", "transient", "soak", "contact", "sweep", "rl")
PIH = [sys.executable, "-c", "from cli import app; app()"]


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


def raw_step_rate(repeats: int, steps: int = 5000, model: str = "reference") -> dict[str, float]:
    """mj_step in C (nstep), no Python in the loop: with the peg resting on the rim, and in
    free space at the hover pose. A probe spends part of its steps descending out of contact,
    so the limit for one probe weights the two rates by its own share of contact ticks."""
    from peg_env.diagnostics import run_probe
    from peg_env.env import PegInHoleEnv

    env = PegInHoleEnv(mode="hover", model=model)
    m, d = env.physics.model, env.physics.data
    env.reset(seed=0, options={"offset": (0.004, 0.0)})
    free = _nstep_rate(m, d, repeats, steps // 5)
    result = run_probe(env, (0.004, 0.0), record=True)
    contacts = d.ncon
    contact = _nstep_rate(m, d, repeats, steps)
    assert result.trace is not None
    # Peg down on the surface: at rest it sits one contact gap above it (both geoms' margins,
    # 10 µm at the default 5 µm; issue 21), so the threshold moves with the margin.
    rest_gap_m = 2 * env.config.contact.margin_m
    share = float(np.mean(result.trace["tip_z_m"] <= rest_gap_m + 1e-6))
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


def _run(args: list[str]) -> str:
    """Run a command, returning its output; on failure raise with the end of its errors."""
    done = subprocess.run(args, cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        tail = "\n".join(done.stderr.strip().splitlines()[-5:])
        command = (["pih", *args[args.index(PIH[-1]) + 1:]] if PIH[-1] in args else args)
        raise RuntimeError(f"{' '.join(command)} failed (exit {done.returncode}):\n{tail}")
    return done.stdout


# Runs a command in a fresh process and prints the peak RSS (kB) of its largest process: a
# process's RUSAGE_CHILDREN covers its waited-for descendants (pool workers included) only.
_PEAK_RSS = ("import resource, subprocess, sys; "
             "rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode; "
             "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(rc)")


def contact_models(repeats: int, probes: int = 40, steps: int = 5000) -> dict[str, dict]:
    """Reference against fast contact model, side by side: probes through env.reset + env.step
    on the same offsets, the two models interleaved in each repeat (so machine load hits both
    alike) and the ratio taken per repeat; then each model's raw mj_step limit. Rates are
    wall-clock; the CPU-time rates of this process are given too (less sensitive to other
    jobs on a shared machine)."""
    from peg_env.env import PegInHoleEnv

    models = ("reference", "fast")
    envs = {m: PegInHoleEnv(mode="hover", model=m) for m in models}
    offsets = np.random.default_rng(0).uniform(-0.01, 0.01, size=(probes, 2))
    wall: dict[str, list[float]] = {m: [] for m in models}
    cpu: dict[str, list[float]] = {m: [] for m in models}
    steps_done: dict[str, list[float]] = {m: [] for m in models}
    for _ in range(repeats):
        for m in models:
            env, sim = envs[m], 0.0
            start, start_cpu = time.perf_counter(), time.process_time()
            for off in offsets:
                env.reset(seed=0, options={"offset": off})
                _, _, _, _, info = env.step([0.0, 0.0])
                sim += info["sim_time"]
            elapsed = time.perf_counter() - start
            wall[m].append(probes / elapsed)
            cpu[m].append(probes / (time.process_time() - start_cpu))
            steps_done[m].append(sim / env.config.wrist.timestep_s / elapsed)
    out: dict[str, dict] = {}
    for m in models:
        raw = raw_step_rate(max(5, repeats), steps, model=m)
        env_steps = statistics.median(steps_done[m])
        out[m] = {"probes_per_s": statistics.median(wall[m]),
                  "cpu_probes_per_s": statistics.median(cpu[m]), "env_steps_per_s": env_steps,
                  "raw": raw, "env_share_of_limit": env_steps / raw["limit_steps_per_s"]}
    out["ratio"] = {"wall": statistics.median(f / r for f, r in zip(wall["fast"],
                                                                      wall["reference"],
                                                                      strict=True)),
                    "cpu": statistics.median(f / r for f, r in zip(cpu["fast"], cpu["reference"],
                                                                     strict=True))}
    return out


def collect_fast(probes: int, repeats: int, tmp: Path) -> dict[str, float]:
    """`pih collect --n N --workers 2 --set model=fast`, wall time of the whole command, with
    the same command for the reference model run right after it in each repeat (ratio per
    repeat: the 2 workers compete with whatever else runs on the machine)."""
    pih = PIH
    walls: dict[str, list[float]] = {"fast": [], "reference": []}
    peaks = []
    for r in range(repeats):
        for model in walls:
            wall, peak = _timed_subprocess(pih + ["collect", "--out",
                                                  str(tmp / f"{model}_{r}.npz"), "--n",
                                                  str(probes), "--workers", "2", "--set",
                                                  f"model={model}", "--overwrite"])
            walls[model].append(wall)
            peaks.append(peak)
    return {"wall_s": statistics.median(walls["fast"]),
            "probes_per_s": probes / statistics.median(walls["fast"]),
            "reference_wall_s": statistics.median(walls["reference"]),
            "ratio": statistics.median(r / f for f, r in zip(walls["fast"], walls["reference"],
                                                             strict=True)),
            "peak_rss_mb": max(peaks), "repeats": repeats}


def contact_report(models: dict, collect: dict | None, probes: int) -> list[str]:
    ref, fast, ratio = models["reference"], models["fast"], models["ratio"]
    lines = [
        "## Contact models side by side (`contact.model`)",
        "",
        "Same 40 offsets through env.reset + env.step, the models interleaved in every repeat. "
        "Raw limits per model as in `raw_step_rate`: mj_step(nstep) in C resting on the rim at "
        "(4, 0) mm and in free space, weighted by one probe's share of contact steps (a fixed "
        "resting pose, so the env can land above 100 % when the sweep averages fewer contacts).",
        "",
        "| quantity | reference | fast | target |",
        "|---|---|---|---|",
        f"| env.reset + env.step probes/s (wall) | {ref['probes_per_s']:.2f} | "
        f"{fast['probes_per_s']:.2f} | |",
        f"| ratio fast / reference (median of per-repeat ratios, wall) | | "
        f"{ratio['wall']:.2f}x | ≥ 2.5x |",
        f"| the same in process CPU time | {ref['cpu_probes_per_s']:.2f} | "
        f"{fast['cpu_probes_per_s']:.2f} ({ratio['cpu']:.2f}x) | |",
    ]
    for label, key, fmt in (("raw `mj_step` rate in contact (nstep in C)", "steps_per_s", ".0f"),
                            ("peg contacts at rest on the rim", "contacts", "d"),
                            ("raw `mj_step` rate in free space", "free_steps_per_s", ".0f"),
                            ("limit for one probe's mix of steps", "limit_steps_per_s", ".0f"),
                            ("ideal probes/s (limit)", "ideal_probes_per_s", ".2f")):
        lines.append(f"| {label} | {ref['raw'][key]:{fmt}} | {fast['raw'][key]:{fmt}} | |")
    lines += [
        f"| env physics steps/s | {ref['env_steps_per_s']:.0f} | {fast['env_steps_per_s']:.0f} "
        "| |",
        f"| env / raw limit of its model | {ref['env_share_of_limit']:.0%} | "
        f"{fast['env_share_of_limit']:.0%} | ≥ 85 % |",
        "",
    ]
    if collect is not None:
        lines += [f"`pih collect --n {probes} --workers 2 --set model=fast`: "
                  f"{collect['wall_s']:.1f} s wall (median of {collect['repeats']}), "
                  f"{collect['probes_per_s']:.1f} probes/s, peak RSS "
                  f"{collect['peak_rss_mb']:.0f} MB (target < 30 s); the same command with "
                  f"`model=reference` right after it: {collect['reference_wall_s']:.1f} s, "
                  f"ratio {collect['ratio']:.2f}x.", ""]
    return lines


def _timed_subprocess(args: list[str]) -> tuple[float, float]:
    """Wall time (s) and peak RSS (MB) of the largest process of a command."""
    start = time.perf_counter()
    out = _run([sys.executable, "-c", _PEAK_RSS, *args])
    return time.perf_counter() - start, int(out.split()[-1]) / 1024


def collect_and_train(probes: int, repeats: int, tmp: Path) -> dict[str, dict[str, float]]:
    pih = PIH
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


def evaluation(episodes: int, workers: int, probes: int, tmp: Path) -> dict[str, float]:
    """`pih evaluate --workers N` of gp-regression on known-location episodes (the DMP
    approach at every reset), on the model `collect_and_train` left in `tmp`, or on one
    collected (2 workers) and trained here from `probes` probes, untimed."""
    model = tmp / "model_0.npz"
    if not model.exists():
        data = tmp / "probes_eval.npz"
        _run(PIH + ["collect", "--out", str(data), "--n", str(probes), "--workers", "2",
                    "--overwrite"])
        _run(PIH + ["train", "--data", str(data), "--out", str(model)])
    wall, peak = _timed_subprocess(PIH + [
        "evaluate", "--policy", "gp-regression", "--protocol", "known-location",
        "--episodes", str(episodes), "--workers", str(workers), "--model", str(model),
        "--results", str(tmp / "eval")])
    report = json.loads((tmp / "eval" / "eval_known-location_gp-regression.json")
                        .read_text(encoding="utf-8"))
    summary = report["summaries"][0]
    return {"episodes": episodes, "workers": workers, "wall_s": wall,
            "episodes_per_s": episodes / wall, "peak_rss_mb": peak,
            "successes": summary["successes"],
            "probes_mean": summary["probes_per_success"]["mean"] or float("nan"),
            "probes": sum(e["probes"] for e in report["episodes"]), "model_probes": probes}


def transient_pair(episodes: int, probes: int, contact_time_s: float, tmp: Path
                   ) -> dict[str, dict[str, float]]:
    """gp-regression (converged probes) against gp-transient (probes stopped `contact_time_s`
    after first contact) on the same known-location episodes, one process each, in the same
    run: wall episodes/s and simulated time per insertion. Each model is trained on `probes`
    probes collected with its own stop rule (untimed)."""
    rules = {"gp-regression": [], "gp-transient": ["--set", "stop_rule=contact_time", "--set",
                                                   f"contact_time_s={contact_time_s:g}"]}
    out: dict[str, dict[str, float]] = {}
    for policy, sets in rules.items():
        data, model = tmp / f"transient_{policy}.npz", tmp / f"transient_{policy}_model.npz"
        _run(PIH + ["collect", "--out", str(data), "--n", str(probes), "--workers", "2",
                    "--overwrite", *sets])
        _run(PIH + ["train", "--data", str(data), "--out", str(model)])
        results = tmp / f"transient_eval_{policy}"
        start = time.perf_counter()
        _run(PIH + ["evaluate", "--policy", policy, "--episodes", str(episodes), "--workers",
                    "1", "--model", str(model), "--results", str(results), *sets])
        wall = time.perf_counter() - start
        summary = json.loads((results / f"eval_known-location_{policy}.json").read_text(
            encoding="utf-8"))["summaries"][0]
        out[policy] = {"wall_s": wall, "episodes_per_s": episodes / wall,
                       "successes": summary["successes"], "episodes": episodes,
                       "sim_time_s": summary["time_to_insertion_s"]["mean"] or float("nan")}
    return out


def soak(probes: int, report_every: int, model: str = "reference") -> list[dict[str, float]]:
    """Many probes on one env (contact model `model`): throughput and memory per block."""
    from peg_env.env import PegInHoleEnv

    env = PegInHoleEnv(mode="hover", model=model)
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


def _warm_worker() -> int:
    """A Ray task importing what a sweep cell imports, held long enough that two of them
    land on two worker processes."""
    import learners.data.collect  # noqa: F401
    import learners.evaluation.evaluate  # noqa: F401
    import learners.models.gp  # noqa: F401
    import learners.models.train  # noqa: F401
    import learners.policies.core  # noqa: F401
    import learners.studies.sweep  # noqa: F401

    time.sleep(1.0)
    return os.getpid()


def sweep_scaling(repeats: int, cells: int, probes: int, episodes: int, tmp: Path
                  ) -> dict[str, float] | None:
    """Ray's local start-up (a fresh `ray.init` until a trivial task has returned), then cells
    per minute of one small fixed spec (`cells` seeds × `probes` probes, gp-regression on
    `episodes` known-location episodes, fast contact, hover pose) with 1 and 2 workers, in one
    local Ray of 2 CPUs whose two worker processes are warmed up first; each repeat runs both
    on fresh folders, the ratio taken per repeat. None without Ray."""
    try:
        import ray
    except ImportError:
        return None
    from learners.runtime import ray_backend
    from learners.studies.sweep import parse_spec, run_sweep

    startup = ray_backend.startup_time_s(1)
    spec = parse_spec({"name": "bench", "set": {"contact.model": "fast", "approach.mode": "hover"},
                       "grid": {"probes": [probes], "seed": list(range(cells))},
                       "policies": ["gp-regression"],
                       "evaluate": {"protocol": "known-location", "episodes": episodes}},
                      "benchmark sweep")
    rates: dict[int, list[float]] = {1: [], 2: []}
    with ray_backend.session(2):
        ray.get([ray.remote(num_cpus=1)(_warm_worker).remote() for _ in range(2)])
        for r in range(repeats):
            for workers in rates:
                start = time.perf_counter()
                run_sweep(spec, tmp / f"sweep_w{workers}_{r}", backend="ray", workers=workers,
                          stage=lambda name: None, log=lambda note: None)
                rates[workers].append(cells * 60 / (time.perf_counter() - start))
    return {"startup_s": startup, "cells": cells, "probes": probes, "episodes": episodes,
            "cells_per_min_w1": statistics.median(rates[1]),
            "cells_per_min_w2": statistics.median(rates[2]),
            "ratio": statistics.median(b / a for a, b in zip(rates[1], rates[2], strict=True)),
            "repeats": repeats}


def sweep_report(s: dict[str, float] | None) -> list[str]:
    lines = ["## Sweeps on Ray (`pih sweep`)", ""]
    if s is None:
        return lines + ["Skipped: Ray is not installed (`pip install -e \".[ray]\"`).", ""]
    return lines + [
        f"A fixed spec of {s['cells']} cells ({s['cells']} seeds × {s['probes']} probes, "
        f"gp-regression on {s['episodes']} known-location episodes, fast contact, hover pose), "
        f"fresh folders, on one local Ray of 2 CPUs with both worker processes warmed up; "
        f"1 and 2 workers in each of {s['repeats']} repeats (wall time of `run_sweep`). "
        "Start-up: a fresh `ray.init` until a trivial task has returned.", "",
        "| quantity | value | target |", "|---|---|---|",
        f"| Ray local start-up | {s['startup_s']:.1f} s | < 15 s |",
        f"| cells/min, 1 worker | {s['cells_per_min_w1']:.2f} | |",
        f"| cells/min, 2 workers | {s['cells_per_min_w2']:.2f} | |",
        f"| ratio 2 / 1 workers (median of per-repeat ratios) | {s['ratio']:.2f}x | ≥ 1.8x |",
        ""]


def rl_training(probes: int, workers: int, tmp: Path) -> dict | None:
    """`train_rl` (fast contact, hover, converged probes, default hyper-parameters) for SAC and
    PPO over a fixed budget (PPO's rounded to whole 500-probe rollouts): wall time of the call
    (worker start-up and checkpoint included) and probes/s of the training itself; next to it
    the wrapped env alone under uniform-random actions in this process. None without the [rl]
    extra."""
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        return None
    from learners.models.rl import RLSettings, train_rl, training_config, wrap_for_training
    from peg_env.env import PegInHoleEnv

    config = training_config()
    env = wrap_for_training(PegInHoleEnv(config))
    env.reset(seed=0)
    env.action_space.seed(0)
    n_env = min(probes, 200)
    start = time.perf_counter()
    for _ in range(n_env):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    out: dict = {"env_probes_per_s": n_env / (time.perf_counter() - start),
                           "workers": workers}
    for algo in ("sac", "ppo"):
        budget = max(500, probes // 500 * 500) if algo == "ppo" else probes // workers * workers
        settings = RLSettings(algo, seed=0, workers=workers, checkpoint_every=budget)
        start = time.perf_counter()
        run = train_rl(tmp / algo, budget, settings, config)
        wall = time.perf_counter() - start
        trained_s = sum(h["wall_s"] for h in run.state["history"])
        out[algo] = {"probes": budget, "wall_s": wall, "train_s": trained_s,
                     "probes_per_s": budget / trained_s}
    return out


def rl_report(r: dict | None) -> list[str]:
    lines = ["## RL training (`pih train-rl`)", ""]
    if r is None:
        return lines + ["Skipped: the [rl] extra is not installed (`pip install -e \".[rl]\"` "
                        "after a CPU torch).", ""]
    lines += [f"Default hyper-parameters, fast contact, hover pose, converged probes, "
              f"{r['workers']} worker process(es); wall time of the whole `train_rl` call "
              "(workers' start-up and the checkpoint included), probes/s of the training "
              "segment. The wrapped env alone, uniform-random actions, one process: "
              f"{r['env_probes_per_s']:.1f} probes/s.", "",
              "| algorithm | probes | wall time s | training s | probes/s (training) |",
              "|---|---|---|---|---|"]
    for algo in ("sac", "ppo"):
        a = r[algo]
        lines.append(f"| {algo} | {a['probes']} | {a['wall_s']:.1f} | {a['train_s']:.1f} | "
                     f"{a['probes_per_s']:.1f} |")
    return lines + [""]


def _command(args: argparse.Namespace) -> str:
    only = f" --only {','.join(args.only)}" if list(args.only) != list(SECTIONS) else ""
    sweep = (f" --sweep-cells {args.sweep_cells} --sweep-probes {args.sweep_probes} "
             f"--sweep-episodes {args.sweep_episodes}" if "sweep" in args.only else "")
    rl = (f" --rl-probes {args.rl_probes} --rl-workers {args.rl_workers}"
          if "rl" in args.only else "")
    return (f"python -m benchmarks --repeats {args.repeats} --probes {args.probes} "
            f"--soak {args.soak} --soak-model {args.soak_model} "
            f"--eval-episodes {args.eval_episodes} "
            f"--transient-episodes {args.transient_episodes}{sweep}{rl}{only}")


def write_report(path: Path, raw: dict | None, env: dict | None, costs: dict | None,
                 evaluated: dict | None, soak_rows: list | None,
                 args: argparse.Namespace, contact_lines: list[str] | None = None,
                 transient: dict | None = None, sweep_lines: list[str] | None = None,
                 rl_lines: list[str] | None = None) -> None:
    lines = [
        "# Benchmarks",
        "",
        f"Command: `{_command(args)}`",
        f"Machine: {platform.platform()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, MuJoCo {mujoco.__version__}, numpy {np.__version__}.",
        f"Medians of {args.repeats} runs; all figures from one run, side by side.",
    ]
    if raw is not None or env is not None:
        lines += ["", "## Probe throughput against MuJoCo's own limit", "",
                  "| quantity | value |", "|---|---|"]
    if raw is not None:
        lines += [
            f"| raw `mj_step` rate in contact ({raw['contacts']} contacts, nstep in C) | "
            f"{raw['steps_per_s']:.0f} steps/s |",
            f"| raw `mj_step` rate in free space | {raw['free_steps_per_s']:.0f} steps/s |",
            f"| physics steps of one converged probe (share in contact) | "
            f"{raw['steps_per_probe']:.0f} ({raw['contact_share']:.0%}) |",
            f"| limit for that mix of steps | {raw['limit_steps_per_s']:.0f} steps/s |",
            f"| ideal probes/s (limit) | {raw['ideal_probes_per_s']:.2f} |",
        ]
    if env is not None:
        lines += [f"| env.reset + env.step probes/s | {env['probes_per_s']:.2f} |",
                  f"| env physics steps/s | {env['steps_per_s']:.0f} |"]
    if raw is not None and env is not None:
        lines.append(f"| ratio env / raw limit | "
                     f"{env['steps_per_s'] / raw['limit_steps_per_s']:.0%} (target ≥ 60 %) |")
    if costs is not None:
        lines += ["", f"## Collection and training ({args.probes} probes)", "",
                  "| job | wall time s | probes/s | peak RSS MB (largest process) |",
                  "|---|---|---|---|"]
        for key in ("collect_w1", "collect_w2"):
            c = costs[key]
            lines.append(f"| `pih collect --workers {key[-1]}` | {c['wall_s']:.1f} | "
                         f"{c['probes_per_s']:.1f} | {c['peak_rss_mb']:.0f} |")
        t = costs["train"]
        lines.append(f"| `pih train` (4 GP models) | {t['wall_s']:.1f} | – | "
                     f"{t['peak_rss_mb']:.0f} |")
    if evaluated is not None:
        e = evaluated
        verdict = "within" if e["wall_s"] < 240 else "over"
        lines += [
            "", f"## Parallel evaluation ({e['episodes']} known-location episodes)", "",
            f"`pih evaluate --policy gp-regression --protocol known-location --episodes "
            f"{e['episodes']} --workers {e['workers']}` (one run; DMP approach at every reset; "
            f"model trained on {e['model_probes']} probes):", "",
            "| quantity | value |", "|---|---|",
            f"| wall time | {e['wall_s']:.1f} s ({verdict} the 240 s target) |",
            f"| episodes/s | {e['episodes_per_s']:.2f} |",
            f"| probes/s (all {e['probes']} probes) | {e['probes'] / e['wall_s']:.1f} |",
            f"| success | {e['successes']}/{e['episodes']}, "
            f"{e['probes_mean']:.2f} probes per success |",
            f"| peak RSS MB (largest process) | {e['peak_rss_mb']:.0f} |",
        ]
    if transient is not None:
        lines += ["", "## Early-stopped probes: episodes/s of gp-regression and gp-transient", "",
                  "Same known-location episodes, one `pih evaluate --workers 1` command each "
                  "(wall time of the whole command); gp-transient stops its probes "
                  "50 ms after first contact (the contact time `pih reproduce` chose, "
                  "results/TRANSIENT.md); each model trained on probes of its own stop rule.", "",
                  "| policy | episodes/s (wall) | success | simulated time to insertion s |",
                  "|---|---|---|---|"]
        for policy, t in transient.items():
            lines.append(f"| {policy} | {t['episodes_per_s']:.2f} | "
                         f"{t['successes']}/{t['episodes']} | {t['sim_time_s']:.2f} |")
        ratio = transient["gp-transient"]["episodes_per_s"] / transient["gp-regression"][
            "episodes_per_s"]
        lines += ["", f"gp-transient runs {ratio:.2f}× as many episodes per second."]
    if soak_rows is not None:
        lines += ["", f"## Soak ({args.soak} probes on one env, contact model "
                      f"{args.soak_model})", "",
                  "| probes done | probes/s in block | RSS MB |", "|---|---|---|"]
        lines += [f"| {r['probes']} | {r['probes_per_s']:.2f} | {r['rss_mb']:.1f} |"
                  for r in soak_rows]
        if soak_rows:
            rates = [r["probes_per_s"] for r in soak_rows]
            growth = soak_rows[-1]["rss_mb"] - soak_rows[0]["rss_mb"]
            lines += ["", f"Throughput spread over the soak: {min(rates):.2f}–{max(rates):.2f} "
                          f"probes/s; RSS change first to last block: {growth:+.1f} MB."]
    if contact_lines:
        lines += [""] + contact_lines
    if sweep_lines:
        lines += [""] + sweep_lines
    if rl_lines:
        lines += [""] + rl_lines
    write_text_atomic(path, "\n".join(lines) + "\n")


def _sections(text: str) -> list[str]:
    chosen = [s.strip() for s in text.split(",") if s.strip()]
    unknown = sorted(set(chosen) - set(SECTIONS))
    if unknown or not chosen:
        raise argparse.ArgumentTypeError(f"unknown sections {unknown}; choose from "
                                         f"{','.join(SECTIONS)}")
    return [s for s in SECTIONS if s in chosen]


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    parser.add_argument("--repeats", type=int, default=3, help="runs per figure (median)")
    parser.add_argument("--probes", type=int, default=1200, help="probes for collect/train")
    parser.add_argument("--soak", type=int, default=10000, help="probes in the soak")
    parser.add_argument("--eval-episodes", type=int, default=1000,
                        help="known-location episodes of the parallel evaluation")
    parser.add_argument("--eval-workers", type=int, default=2,
                        help="worker processes of the parallel evaluation")
    parser.add_argument("--only", type=_sections, default=list(SECTIONS),
                        help=f"comma-separated sections to run, of {','.join(SECTIONS)}")
    parser.add_argument("--transient-episodes", type=int, default=200,
                        help="episodes per policy of the gp-regression/gp-transient comparison")
    parser.add_argument("--soak-model", choices=("reference", "fast"), default="reference",
                        help="contact model of the soak")
    parser.add_argument("--sweep-cells", type=int, default=4,
                        help="cells (seeds) of the fixed spec of the sweep section")
    parser.add_argument("--sweep-probes", type=int, default=100,
                        help="training probes per cell of the sweep section")
    parser.add_argument("--sweep-episodes", type=int, default=20,
                        help="evaluation episodes per cell of the sweep section")
    parser.add_argument("--rl-probes", type=int, default=1000,
                        help="training probes per algorithm of the rl section")
    parser.add_argument("--rl-workers", type=int, default=2,
                        help="env worker processes of the rl section")
    parser.add_argument("--out", type=Path, default=Path("results") / "BENCHMARKS.md",
                        help="report file (default: results/BENCHMARKS.md here)")
    args = parser.parse_args(argv)
    for name in ("repeats", "eval_workers"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1")
    for name in ("probes", "soak", "eval_episodes", "transient_episodes"):
        if getattr(args, name) < 10:
            parser.error(f"--{name.replace('_', '-')} must be >= 10")
    for name, low in (("sweep_cells", 2), ("sweep_probes", 20), ("sweep_episodes", 1),
                      ("rl_probes", 10), ("rl_workers", 1)):
        if getattr(args, name) < low:
            parser.error(f"--{name.replace('_', '-')} must be >= {low}")
    if args.out.exists() and args.out.is_dir():
        parser.error(f"--out {args.out} is a folder; give a file path")
    raw = env = costs = evaluated = rows = contact = transient = swept = None
    if "raw" in args.only:
        print("raw step rate ...", flush=True)
        raw = raw_step_rate(max(5, args.repeats))
        print(raw, flush=True)
    if "env" in args.only:
        print("env probe rate ...", flush=True)
        env = env_probe_rate(max(5, args.repeats))
        print(env, flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        if "collect" in args.only:
            print("collect and train ...", flush=True)
            costs = collect_and_train(args.probes, args.repeats, Path(tmp))
            print(costs, flush=True)
        if "evaluate" in args.only:
            print(f"evaluate {args.eval_episodes} episodes, {args.eval_workers} workers ...",
                  flush=True)
            evaluated = evaluation(args.eval_episodes, args.eval_workers, args.probes,
                                   Path(tmp))
            print(evaluated, flush=True)
    if "transient" in args.only:
        print("gp-regression against gp-transient ...", flush=True)
        with tempfile.TemporaryDirectory() as tmp:
            transient = transient_pair(args.transient_episodes, min(args.probes, 600), 0.05,
                                       Path(tmp))
        print(transient, flush=True)
    if "soak" in args.only:
        print("soak ...", flush=True)
        rows = soak(args.soak, max(1, args.soak // 10), args.soak_model)
    if "contact" in args.only:
        print("contact models side by side ...", flush=True)
        models = contact_models(max(5, args.repeats))
        print(models, flush=True)
        with tempfile.TemporaryDirectory() as tmp:
            print("collect with both contact models ...", flush=True)
            fast_collect = collect_fast(args.probes, args.repeats, Path(tmp))
        print(fast_collect, flush=True)
        contact = contact_report(models, fast_collect, args.probes)
    if "sweep" in args.only:
        print("sweep cells/min with 1 and 2 Ray workers ...", flush=True)
        with tempfile.TemporaryDirectory() as tmp:
            scaling = sweep_scaling(args.repeats, args.sweep_cells, args.sweep_probes,
                                    args.sweep_episodes, Path(tmp))
        print(scaling, flush=True)
        swept = sweep_report(scaling)
    trained = None
    if "rl" in args.only:
        print(f"RL training, {args.rl_probes} probes per algorithm ...", flush=True)
        with tempfile.TemporaryDirectory() as tmp:
            measured = rl_training(args.rl_probes, args.rl_workers, Path(tmp))
        print(measured, flush=True)
        trained = rl_report(measured)
    write_report(args.out, raw, env, costs, evaluated, rows, args, contact, transient, swept,
                 trained)
    print(f"wrote {args.out}")
    return args.out
