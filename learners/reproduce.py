"""`pih reproduce`: the whole pipeline from scratch, rewriting a results folder.

demo -> GAC figure -> collect -> train -> wrench sweep -> RMSE study -> both protocols for every
policy -> sensor-noise rerun -> results/README.md. Intermediate files go to `<work>/`; each stage
writes its outputs atomically, so an interrupted run loses at most the stage it was in, and
`resume=True` skips stages whose outputs are already there (collections resume chunk-wise).
"""

from __future__ import annotations

import json
import platform
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from peg_env.approach import demonstration_path
from peg_env.atomic_io import write_text_atomic
from peg_env.config import PegInHoleConfig, build_config
from peg_env.demonstration import load_demonstration

from . import figures
from .analysis import dmp_figure, gac_figure, rmse_vs_misalignment, wrench_sweep
from .collect import collect_once, uniform_plan
from .evaluate import ProtocolConfig, evaluate_policies, markdown_table
from .gp import MisalignmentModel
from .stages import Stages
from .train import save_trained, train_model
from .transient import TransientSizes, run_transient_experiment

PAPER = {"gpc_accuracy": {"x": 0.97, "y": 1.0},
         "known-location": {"gp-sign": (79, 80), "lfd": (0, 80)},
         "moving-hole": {"gp-sign": (48, 50), "lfd": (0, 50)}}
NOISE = {"force_noise_std_n": 0.2, "torque_noise_std_nm": 0.01}  # a real F/T sensor's level


@dataclass(frozen=True)
class ReproduceSizes:
    """How big each stage is; `quick()` is the under-five-minutes smoke version."""

    probes: int = 1200
    sweep_points: int = 41
    rmse_models: int = 50
    rmse_subset: int = 600
    known_location_episodes: int = 80
    moving_hole_episodes: int = 50
    spiral_episodes: int | None = None  # None: as many as the others
    noise_probes: int = 1200
    noise_episodes: int = 80
    transient: TransientSizes = TransientSizes()

    @classmethod
    def quick(cls) -> ReproduceSizes:
        return cls(probes=200, sweep_points=15, rmse_models=3, rmse_subset=150,
                   known_location_episodes=8, moving_hole_episodes=6, spiral_episodes=3,
                   noise_probes=200, noise_episodes=6,
                   transient=TransientSizes(probes=150, splits=2, subset=120, episodes=8,
                                            moving_hole_episodes=4, noise_episodes=4))


def reproduce(results: Path, work: Path, sizes: ReproduceSizes, seed: int = 0,
              workers: int | None = None, resume: bool = False, command: str = "pih reproduce",
              log: Callable[[str], None] = print,
              progress: Callable[[str, int, int], None] | None = None,
              config: PegInHoleConfig | None = None) -> dict[str, Any]:
    """Run every stage under `config` (default: the paper's) with `workers` processes for
    collection and evaluation (None: all cores); returns the collected numbers (also written
    to results/)."""
    results.mkdir(parents=True, exist_ok=True)
    work.mkdir(parents=True, exist_ok=True)
    config = config or build_config()
    numbers: dict[str, Any] = {"seed": seed, "sizes": asdict(sizes), "command": command,
                               "config_hash": config.config_hash(), "config": config.to_dict()}
    stage = Stages(log, progress)
    evaluation_stages = stage.per_policy

    stage("demonstration and DMP figure")
    dmp_figure(load_demonstration(demonstration_path(config.approach.demonstration)),
               results / "fig_dmp.png")
    stage("GAC convergence figure")
    gac_figure(_env(config.replace(mode="hover")), (0.004, 0.0), 2.0,
               results / "fig_gac_convergence.png")

    bar = stage(f"collect {sizes.probes} probes")
    dataset = collect_once(uniform_plan(config, sizes.probes, seed), work / "probes.npz",
                           workers, resume, bar)
    numbers["collection"] = {"probes": len(dataset), "contact": int(dataset.contact_mask.sum()),
                             "inserted": int(dataset.inserted.sum()),
                             "unconverged": int((~dataset.converged & ~dataset.inserted).sum())}

    stage("train GP models")
    model_path = work / "model.npz"
    model, metrics = train_model(dataset, seed=seed)
    save_trained(model, metrics, dataset, model_path)
    numbers["train"] = metrics
    _write_gpc_table(metrics, results / "gpc_accuracy.md", sizes.probes)

    stage("wrench sweep along y")
    sweep = wrench_sweep(config, work / "sweep_y.npz", n_points=sizes.sweep_points,
                         workers=workers)
    figures.plot_wrench_vs_misalignment(sweep.offset[:, 1], sweep.wrench, sweep.inserted,
                                        float(sweep.offset[0, 0]),
                                        results / "fig_wrench_vs_misalignment.png")
    numbers["sweep_fz_n"] = {"min": float(sweep.wrench[~sweep.inserted, 2].min()),
                             "max": float(sweep.wrench[~sweep.inserted, 2].max())}

    bar = stage(f"RMSE against misalignment over {sizes.rmse_models} random splits")
    subset = _subset(dataset, sizes.rmse_subset, seed)
    rmse = rmse_vs_misalignment(
        subset, n_models=sizes.rmse_models, seed=seed, progress=bar,
        model_factory=lambda s: MisalignmentModel(random_state=s, n_restarts_optimizer=0,
                                                  max_opt_points=200))
    figures.plot_rmse_vs_misalignment(rmse, results / "fig_rmse_vs_misalignment.png")
    numbers["rmse_vs_misalignment"] = {k: np.asarray(v).tolist() for k, v in rmse.items()}

    policies = ("gp-sign", "gp-regression", "analytic", "lfd", "spiral")
    evaluations = {}
    for protocol, n in (("known-location", sizes.known_location_episodes),
                        ("moving-hole", sizes.moving_hole_episodes)):
        episodes = {name: (sizes.spiral_episodes or n) if name == "spiral" else n
                    for name in policies}
        evaluations[protocol] = evaluate_policies(
            config, policies, protocol, episodes, seed, protocols=ProtocolConfig(),
            model_path=model_path, workers=workers, results=results,
            progress=evaluation_stages(f"evaluate {{policy}} on {protocol} "
                                       "({episodes} episodes)")).summaries
    numbers["evaluations"] = evaluations

    noisy_config = config.replace(**NOISE)
    bar = stage(f"sensor noise: collect {sizes.noise_probes} noisy probes")
    noisy = collect_once(uniform_plan(noisy_config, sizes.noise_probes, seed),
                         work / "probes_noisy.npz", workers, resume, bar)
    noisy_model, noisy_metrics = train_model(noisy, seed=seed)
    save_trained(noisy_model, noisy_metrics, noisy, work / "model_noisy.npz")
    noise = evaluate_policies(
        noisy_config, ("gp-sign", "gp-regression"), "known-location", sizes.noise_episodes,
        seed, protocols=ProtocolConfig(), model_path=work / "model_noisy.npz", workers=workers,
        results=results, stem="eval_noise",
        header=f"F/T noise σ = {NOISE['force_noise_std_n']} N, "
               f"{NOISE['torque_noise_std_nm']} N·m; trained on noisy data.\n\n",
        progress=evaluation_stages("sensor noise: evaluate {policy}"))
    numbers["noise"] = {"train": noisy_metrics, "evaluations": noise.summaries}
    transient = run_transient_experiment(
        config, NOISE, work, results, sizes.transient,
        {"noise-free": model_path, "F/T noise": work / "model_noisy.npz"}, seed=seed,
        workers=workers, resume=resume, stage=stage, evaluation_stages=evaluation_stages)
    numbers["transient"] = {name: {k: run[k] for k in ("contact_time_s", "sufficient",
                                                      "summaries", "time_split_s")}
                            for name, run in transient["runs"].items()}
    numbers["wall_time_s"] = stage.elapsed_s
    numbers["machine"] = {"python": platform.python_version(), "platform": platform.platform()}
    write_text_atomic(results / "numbers.json", json.dumps(numbers, indent=1, default=float))
    write_text_atomic(results / "README.md", results_readme(numbers, sizes))
    log(f"[{stage.elapsed_s:6.0f} s] done; wrote {results}")
    return numbers


def _env(config: PegInHoleConfig) -> Any:
    from peg_env.env import PegInHoleEnv

    return PegInHoleEnv(config)


def _subset(dataset: Any, n: int, seed: int) -> Any:
    """`n` random probes of the dataset: every per-probe array subset alike, traces dropped."""
    from dataclasses import fields, replace

    if n >= len(dataset):
        return dataset
    idx = np.sort(np.random.default_rng(seed + 1).permutation(len(dataset))[:n])
    per_probe = {f.name: getattr(dataset, f.name)[idx] for f in fields(dataset)
                 if isinstance(getattr(dataset, f.name), np.ndarray)
                 and getattr(dataset, f.name).shape[:1] == (len(dataset),)}
    return replace(dataset, traces=None, **per_probe)


def _write_gpc_table(metrics: dict[str, Any], path: Path, probes: int) -> None:
    rows = "\n".join(
        f"| {a} | {metrics[f'sign_acc_{a}']:.3f} | {PAPER['gpc_accuracy'][a]:.2f} | "
        f"{metrics[f'rmse_{a}'] * 1e3:.3f} |" for a in ("x", "y"))
    write_text_atomic(
        path,
        f"# Direction classification accuracy (held-out)\n\n"
        f"GP classifiers on {metrics['n_train']} training probes, tested on "
        f"{metrics['n_test']} held-out probes (of {probes} collected).\n\n"
        f"| axis | ours | paper (Table I) | GPR RMSE ours [mm] |\n|---|---|---|---|\n{rows}\n")


def _rate(summary: dict[str, Any]) -> str:
    return f"{summary['successes']}/{summary['episodes']}"


def results_readme(numbers: dict[str, Any], sizes: ReproduceSizes) -> str:
    """Our numbers next to the paper's, with one sentence each on where they differ and why."""
    ev = numbers["evaluations"]
    by = {p: {s["policy"]: s for s in ev[p]} for p in ev}
    tr = numbers["train"]
    lines = [
        "# Results: pih against Jha et al. (2022)",
        "",
        f"Regenerate everything with `{numbers['command']}` "
        f"(this run: {numbers['wall_time_s'] / 60:.1f} min on {numbers['machine']['platform']},"
        f" Python {numbers['machine']['python']}, config hash {numbers['config_hash']}).",
        f"Sizes: {sizes.probes} probes, {sizes.known_location_episodes} known-location and "
        f"{sizes.moving_hole_episodes} moving-hole episodes per policy.",
        "",
        "## Table II: insertion success",
        "",
        "| experiment | LfD+SL (gp-sign) ours | paper | LfD ours | paper | gp-regression ours |"
        " analytic (closed form) | spiral ours |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for protocol in ("moving-hole", "known-location"):
        b = by[protocol]
        k, n = PAPER[protocol]["gp-sign"]
        k0, n0 = PAPER[protocol]["lfd"]
        lines.append(f"| {protocol} | {_rate(b['gp-sign'])} | {k}/{n} | {_rate(b['lfd'])} | "
                     f"{k0}/{n0} | {_rate(b['gp-regression'])} | {_rate(b['analytic'])} | "
                     f"{_rate(b['spiral'])} |")
    lines += [
        "",
        "- LfD: a U[-R, R]² error lands inside the 1 mm capture radius with probability "
        "π(1 mm)²/(20 mm)² ≈ 0.8 %, so a success or two in 80 is chance, not a difference from "
        "the paper's 0/80.",
        "- LfD+SL: our classifier steps use the paper's 2 mm unit step with its suggested "
        "adaptation (halving on a sign flip); the simulated wrench is noise-free and the "
        "geometry exact, which is why it can match or exceed the robot's rate.",
        "- Moving hole: the camera model (bias (4, −3) mm, noise 1.5 mm per axis) is ours, the "
        "paper does not give its numbers; errors beyond R can leave the method's working range.",
        "- Moving hole: with our Cartesian wrist, moving the hole changes no physics (the wrist's "
        "stiffness and the contact are the same everywhere in the region), so this row differs "
        "from known-location only in its error distribution.",
        "- Spiral search is bounded by the same 15 mm divergence rule as every policy, which "
        "rules out errors larger than about 7.5 mm for a spiral centred on the estimate.",
        "- analytic: the closed form the paper argues against (after Gottschlich and Kak): the "
        "moments give the support's centroid, the overlap geometry (uniform pressure) its "
        "distance; calibrated grasp and exact geometry make this its best case. The simulated "
        "contact puts the load on a few points per wedge, not a uniform pressure, so its size "
        "estimate runs 1.4-1.7× long; halving on sign flips absorbs that.",
        "",
        "Full tables (probes per success, simulated time to insertion, peak force, failures):",
        "",
        markdown_table(ev["known-location"] + ev["moving-hole"]),
        "## Table I: direction classification accuracy",
        "",
        f"| axis | ours | paper |\n|---|---|---|\n"
        f"| x | {tr['sign_acc_x']:.3f} | 0.97 |\n| y | {tr['sign_acc_y']:.3f} | 1.0 |",
        "",
        f"Held-out RMSE of the GP regressors: x {tr['rmse_x'] * 1e3:.2f} mm, "
        f"y {tr['rmse_y'] * 1e3:.2f} mm (n = {tr['n_test']}). The paper reports the classifier "
        "only; the regressors are the basis of our gp-regression policy.",
        "",
        "## Figures",
        "",
        "- `fig_gac_convergence.png`: GAC wrench settling at v(1−γ)/K_a next to the stiffness "
        "follower's growing force (paper Fig. 3).",
        f"- `fig_wrench_vs_misalignment.png`: the six wrench components along y at fixed x; Fz "
        f"stays within [{numbers['sweep_fz_n']['min']:.2f}, {numbers['sweep_fz_n']['max']:.2f}]"
        " N (the paper: constant) and the moments are non-linear in the offset (paper Fig. 4).",
        f"- `fig_rmse_vs_misalignment.png`: regressor RMSE against misalignment, mean over "
        f"{sizes.rmse_models} models on random splits of {sizes.rmse_subset} probes "
        "(paper Fig. 5).",
        "- `fig_dmp.png`: the demonstration, its DMP reproduction and three new goals.",
        "",
        "## Sensor noise",
        "",
        "F/T noise σ = 0.2 N and 0.01 N·m, models trained on equally noisy data:",
        "",
        markdown_table(numbers["noise"]["evaluations"]),
        "## Learning from the transient (gp-transient)",
        "",
        "Probes stopped a fixed time after first contact instead of at convergence; the study, "
        "the chosen contact times and where the time goes are in `TRANSIENT.md`.",
        "",
        *[line for name, run in numbers["transient"].items() for line in (
            f"{name}: contact time {run['contact_time_s'] * 1e3:g} ms.", "",
            markdown_table(run["summaries"]))],
    ]
    return "\n".join(lines) + "\n"
