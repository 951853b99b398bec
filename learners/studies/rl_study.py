"""`pih rl-study`: how many probes RL needs, measured against the GP policies' training sets.

The paper prefers supervised learning to RL because it "avoids the need for prolonged random
exploration" but never measures it. This study does: for each algorithm and seed it trains a
`pih train-rl` run (resuming), evaluates the exported actor at every checkpoint on the same
fixed known-location episodes (default: 100 episodes from evaluation seed 1000, the episodes
of the sample-efficiency sweep), and records success with its Wilson interval and probes per
insertion against the training probes used. Each checkpoint's result is a JSON file in the
run's `curve/` folder, so an interrupted study repeats no evaluation.

Methods are algorithm × memory (`learners.models.rl.MEMORIES`; run folders `OUT/sac-seed0`,
`OUT/sac-stack4-seed0`, `OUT/ppo-lstm-seed0`, ...), with hyper-parameters per method (`pih
rl-study --tuned results/rl_search.json`: the winners of `pih rl-search`). A study interrupted
or not yet trained to its budget is reported as it stands with `report_only` (marked partial
in RL.md). SAC runs carry per-checkpoint diagnostics (`learners.models.rl.sac_diagnostics`),
tabulated in RL.md beside the evaluation; `results/rl_notes.md`, if present, is included in
RL.md verbatim (the choices and measurements a generated table cannot state).

`write_rl_report` draws the curves and, on the same axes, the GP policies' success against
training-set size from `results/sample_efficiency.json` (`pih sweep
configs/sweeps/sample-efficiency.yaml`), and tabulates the probes each method needs to reach
90 % and 99 % success (`results/RL.md`, `fig_rl_vs_gp.png`, `rl_study.json`).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from learners.evaluation.thresholds import THRESHOLDS, gp_curves, threshold_table
from learners.models.rl_policy import policy_sha256
from learners.reporting.results_readme import write_results_readme
from learners.runtime.versions import software_versions
from peg_env.atomic_io import write_text_atomic
from peg_env.config import PegInHoleConfig

EVAL_SEED = 1000
CURVE_DIR = "curve"
NOTES_FILE = "rl_notes.md"  # hand-written notes RL.md includes (choices, costs, diagnosis)
STUDY_FILE = "rl_study.json"  # the study's report in the results folder (`write_rl_report`)


def method_name(algo: str, memory: str = "none", history: int = 4) -> str:
    """sac, ppo (no memory: the names of the runs before memory), sac-correction,
    sac-stack4, ppo-lstm, ..."""
    if memory == "none":
        return algo
    return f"{algo}-stack{history}" if memory == "stack" else f"{algo}-{memory}"


def run_folder(out: Path, algo: str, seed: int, memory: str = "none",
               history: int = 4) -> Path:
    return Path(out) / f"{method_name(algo, memory, history)}-seed{seed}"


def episode_return(record: Any, config: PegInHoleConfig) -> float:
    """The env's (undiscounted) return of an evaluated episode: +1 on insertion, probe_cost per
    probe, and for a terminal failure the probes left (`episode.charge_unused_probes`)."""
    from peg_env.env import TERMINAL_FAILURES

    e = config.episode
    charged = e.max_probes - record.probes if (
        e.charge_unused_probes and not record.success and record.failure in TERMINAL_FAILURES
    ) else 0
    return float(record.success) - e.probe_cost * (record.probes + max(0, charged))


def learning_curve(run_path: Path, episodes: int = 100, eval_seed: int = EVAL_SEED,
                   workers: int | None = 1, every: int | None = None,
                   progress: Callable[[str, int, int], None] | None = None
                   ) -> list[dict[str, Any]]:
    """Success of the run's exported actor at every committed checkpoint (or every `every`
    probes of them) on `episodes` known-location episodes from `eval_seed`, in the run's own
    configuration. A checkpoint already evaluated with the same policy file, episodes and seed
    is read back from `curve/point_NNNNNNNN.json`."""
    from learners.evaluation.evaluate import evaluate_policies
    from learners.models.rl import RLError, read_run

    run = read_run(run_path)
    if run is None:
        raise RLError(f"{run_path} holds no pih train-rl run")
    config = run.config
    points = []
    for probes, policy in run.policies().items():
        if every and probes % every:
            continue
        digest = policy_sha256(policy)
        cached = run.path / CURVE_DIR / f"point_{probes:08d}.json"
        if cached.is_file():
            point = json.loads(cached.read_text(encoding="utf-8"))
            if (point.get("policy_sha256"), point.get("episodes"), point.get("eval_seed")) == \
                    (digest, episodes, eval_seed):
                points.append(point)
                continue
        got = evaluate_policies(
            config, ["rl"], "known-location", episodes, eval_seed, model_path=policy,
            workers=workers, results=run.path / CURVE_DIR, stem=f"eval_{probes:08d}",
            progress=progress and (lambda name, d, t, n=probes: progress(
                f"{run.path.name} @ {n} probes", d, t)))
        s = got.summaries[0]
        point = {"train_probes": probes, "episodes": s["episodes"], "successes": s["successes"],
                 "success_rate": s["success_rate"], "wilson_low": s["wilson95"][0],
                 "wilson_high": s["wilson95"][1],
                 "mean_probes_success": s["probes_per_success"]["mean"],
                 "mean_time_success_s": s["time_to_insertion_s"]["mean"],
                 "failures": s["failures"], "eval_seed": eval_seed, "policy_sha256": digest,
                 "mean_return": float(np.mean([episode_return(r, config)
                                               for r in got.records]))}
        write_text_atomic(cached, json.dumps(point, indent=1))
        points.append(point)
    return points


def study_methods(algos: Sequence[str], memories: Sequence[str], history: int = 4
                  ) -> list[tuple[str, str]]:
    """(algo, memory) pairs of the grid; memory "lstm" (RecurrentPPO) only with ppo."""
    return [(a, m) for m in memories for a in algos if not (m == "lstm" and a != "ppo")]


def run_rl_study(out: Path, results: Path, algos: Sequence[str], seeds: Sequence[int],
                 probes: int, eval_every: int = 500, workers: int = 1, episodes: int = 100,
                 eval_seed: int = EVAL_SEED, config: PegInHoleConfig | None = None,
                 hyperparameters: dict[str, dict[str, Any]] | None = None,
                 sample_efficiency: Path | None = None, gp_preset: str | None = None,
                 command: str = "", stage: Callable[[str], Any] = print,
                 progress: Callable[[str, int, int], None] | None = None,
                 memories: Sequence[str] = ("none",), history: int = 4,
                 report_only: bool = False) -> dict[str, Any]:
    """Train every (algo, memory, seed) run to `probes` (resuming; checkpoints every
    `eval_every`), evaluate every checkpoint, then write the report into `results`.
    `hyperparameters` by method name (`method_name`) or algorithm. `report_only`: train
    nothing, report what the run folders have committed (runs short of `probes` are marked
    partial). `stage(text)` may return a `progress(done, total)` callable for that stage's
    training bar."""
    from learners.models.rl import (
        RLError,
        RLSettings,
        read_run,
        settings_differences,
        train_rl,
        training_config,
    )

    config = config or training_config()
    hyperparameters = hyperparameters or {}
    if not algos or not seeds or not memories:
        raise RLError("the study needs at least one algorithm, memory and seed")
    if len(set(seeds)) != len(seeds) or len(set(algos)) != len(algos) or \
            len(set(memories)) != len(memories):
        raise RLError(f"repeated algorithms, memories or seeds: {list(algos)} / "
                      f"{list(memories)} / {list(seeds)}")
    if episodes < 1:
        raise RLError(f"episodes must be >= 1, got {episodes}")
    methods = study_methods(algos, memories, history)
    if not methods:
        raise RLError("memory 'lstm' is RecurrentPPO: add --algo ppo")
    settings = {}
    for a, m in methods:
        name = method_name(a, m, history)
        hp = hyperparameters.get(name, hyperparameters.get(a, {}))
        for s in seeds:
            settings[(a, m, s)] = RLSettings(a, s, workers, eval_every, hp, m, history)
    for setting in settings.values():  # every input error before the first probe
        setting.check(probes)
    runs: dict[str, dict[str, Any]] = {}
    report = Path(results) / STUDY_FILE
    kept = _finished_runs(report, probes, eval_every, episodes, eval_seed, config)
    for (algo, memory, seed), setting in settings.items():
        name = method_name(algo, memory, history)
        path = run_folder(out, algo, seed, memory, history)
        earlier = kept.get(name, {}).get(str(seed))
        if earlier is not None and read_run(path) is None and not settings_differences(
                earlier["settings"], setting):
            stage(f"rl-study: {name} seed {seed}: finished to {earlier['probes_done']} probes "
                  f"in {report} (no run folder here), taken from it")
            # a longer run read to this budget: its points and probes up to it, so that a
            # later, longer study does not take a curve cut short for a finished one
            runs.setdefault(name, {})[str(seed)] = {
                **earlier, "probes_done": min(earlier["probes_done"], probes),
                "points": [q for q in earlier["points"] if q["train_probes"] <= probes]}
            continue
        if report_only:
            run = read_run(path)
            if run is None:
                continue
            if run.state["settings"] != setting.to_dict():
                from learners.models.rl import _check_same_run

                _check_same_run(run, setting, setting.env_config(config))
        else:
            bar = stage(f"rl-study: train {name} seed {seed} to {probes} probes")
            run = train_rl(path, probes, setting, config,
                           progress=bar if callable(bar) else None)
        stage(f"rl-study: evaluate {name} seed {seed} at every {eval_every} probes")
        points = learning_curve(path, episodes, eval_seed, workers, progress=progress)
        runs.setdefault(name, {})[str(seed)] = {
            "folder": str(path), "points": points, "probes_done": run.probes_done,
            "train_wall_s": sum(h["wall_s"] for h in run.state["history"]),
            "settings": run.state["settings"], "diagnostics": read_diagnostics(path)}
    study = {"schema_version": 2, "command": command, "algos": list(algos),
             "memories": list(memories), "history": history, "methods": list(runs),
             "seeds": list(seeds), "probes": probes, "eval_every": eval_every,
             "episodes": episodes, "eval_seed": eval_seed, "config": config.to_dict(),
             "config_hash": config.config_hash(), "runs": runs}
    write_rl_report(study, results, sample_efficiency, gp_preset)
    return study


def _finished_runs(report: Path, probes: int, eval_every: int, episodes: int, eval_seed: int,
                   config: PegInHoleConfig) -> dict[str, dict[str, Any]]:
    """The runs an earlier report (`rl_study.json`) holds trained to at least `probes` and
    evaluated as this study evaluates them (checkpoint interval, episodes, seed, the same
    configuration), by method and seed. Why: the report is what survives a machine that is
    not kept (run folders under runs/ are not committed), and a finished run trained with
    the same settings is the same run, since runs are bit-identical under their seed; a
    run short of `probes` cannot be continued without its checkpoint and is trained again."""
    if not report.is_file():
        return {}
    earlier = json.loads(report.read_text(encoding="utf-8"))
    same = ((earlier.get("config_hash"), earlier.get("eval_every"), earlier.get("episodes"),
             earlier.get("eval_seed")) == (config.config_hash(), eval_every, episodes,
                                           eval_seed))
    if not same:
        return {}
    return {name: {seed: run for seed, run in seeds.items()
                   if run.get("probes_done", 0) >= probes}
            for name, seeds in earlier.get("runs", {}).items()}


def read_diagnostics(run_path: Path) -> list[dict[str, Any]]:
    """The run's diagnostics (`learners.models.rl.sac_diagnostics` or `ppo_diagnostics`), one
    per checkpoint."""
    from learners.models.rl import DIAGNOSTICS_DIR

    folder = Path(run_path) / DIAGNOSTICS_DIR
    if not folder.is_dir():
        return []
    return [json.loads(p.read_text(encoding="utf-8"))
            for p in sorted(folder.glob("diag_*.json"))]


MERGE_KEYS = ("config_hash", "probes", "eval_every", "episodes", "eval_seed")


def merge_rl_studies(sources: Sequence[tuple[Path, Sequence[str] | None]],
                     command: str = "") -> dict[str, Any]:
    """One study from the finished runs of several `rl_study.json` reports, for a report of
    final runs that were trained by separate `pih rl-study` commands (each with its own
    hyper-parameters). Each source is (results folder or its rl_study.json, the methods to
    take from it, None: all). Why: methods trained at different settings cannot come from one
    `pih rl-study` command, and retraining them to report them together costs hours. The
    sources must have evaluated alike (configuration, budget, checkpoint interval, episodes,
    evaluation seed), or their curves are not comparable; a method may come from one source
    only."""
    from learners.models.rl import RLError

    if not sources:
        raise RLError("name at least one rl_study.json (or the results folder holding it)")
    merged: dict[str, Any] | None = None
    runs: dict[str, dict[str, Any]] = {}
    taken: list[dict[str, Any]] = []
    for where, methods in sources:
        path = Path(where) / STUDY_FILE if Path(where).is_dir() else Path(where)
        if not path.is_file():
            raise RLError(f"{where}: no {STUDY_FILE} there (run `pih rl-study` into it first)")
        study = json.loads(path.read_text(encoding="utf-8"))
        chosen = list(study["runs"]) if methods is None else list(methods)
        unknown = [m for m in chosen if m not in study["runs"]]
        if unknown:
            raise RLError(f"{path}: no method {unknown} (it has {list(study['runs'])})")
        if merged is None:
            merged = {k: study[k] for k in (*MERGE_KEYS, "config")}
            merged["gp_preset"] = study.get("gp_preset")
        differ = [k for k in MERGE_KEYS if study[k] != merged[k]]
        if differ:
            raise RLError(f"{path} was evaluated differently from the first source ("
                          + ", ".join(f"{k} {study[k]} against {merged[k]}" for k in differ)
                          + "): its curves cannot be compared")
        repeated = [m for m in chosen if m in runs]
        if repeated:
            raise RLError(f"method {repeated} is in more than one source: pick one with "
                          f"FOLDER:METHOD")
        for m in chosen:
            runs[m] = study["runs"][m]
        taken.append({"source": str(path), "command": study.get("command", ""),
                      "methods": chosen})
    assert merged is not None
    settings = [run["settings"] for seeds in runs.values() for run in seeds.values()]
    histories = {s.get("history") for s in settings if s.get("memory") == "stack"}
    return {"schema_version": 2, "command": command,
            "algos": sorted({s["algo"] for s in settings}),
            "memories": sorted({s.get("memory", "none") for s in settings}),
            "history": histories.pop() if len(histories) == 1 else None,
            "methods": list(runs),
            "seeds": sorted({int(seed) for seeds in runs.values() for seed in seeds}),
            **merged, "runs": runs, "sources": taken}


def write_rl_report(study: dict[str, Any], results: Path,
                    sample_efficiency: Path | None = None,
                    gp_preset: str | None = None) -> dict[str, Path]:
    """`fig_rl_vs_gp.png`, `RL.md` and `rl_study.json` in `results`, the GP rows of
    `gp_preset` (None: the sweep's cells without a preset) read from `sample_efficiency`
    (default: `results/sample_efficiency.json`; RL only if absent)."""
    results = Path(results)
    source = Path(sample_efficiency) if sample_efficiency else results / "sample_efficiency.json"
    gp = gp_curves(json.loads(source.read_text(encoding="utf-8")), gp_preset) \
        if source.is_file() else {}
    rl = {f"rl-{algo}": {int(seed): run["points"] for seed, run in seeds.items()}
          for algo, seeds in study["runs"].items()}
    table = threshold_table({**rl, **gp})
    gp_probe = None
    if gp:
        spec_set = json.loads(source.read_text(encoding="utf-8")).get("spec", {}).get("set", {})
        rule = spec_set.get("probe.stop_rule", "converged")
        gp_probe = (f"stopped {spec_set.get('probe.contact_time_s', 0.05) * 1000:.0f} ms after "
                    "first contact" if rule == "contact_time" else "converged")
    notes_path = results / NOTES_FILE
    full = {**study, "gp_source": str(source) if gp else None, "gp_preset": gp_preset,
            "gp_probe": gp_probe,
            "notes": notes_path.read_text(encoding="utf-8") if notes_path.is_file() else None,
            "gp_file_found": source.is_file(), "thresholds": table,
            "versions": software_versions()}
    paths = {"json": write_text_atomic(results / STUDY_FILE, json.dumps(full, indent=1)),
             "figure": plot_rl_vs_gp(rl, gp, results / "fig_rl_vs_gp.png"),
             "md": write_text_atomic(results / "RL.md", rl_report(full, source))}
    write_results_readme(results)
    return paths


def _cell(value: float | None, budget: int) -> str:
    return f"not reached within budget {budget}" if value is None else f"{value:.0f}"


def rl_report(full: dict[str, Any], source: Path) -> str:
    """RL.md: what was run, the thresholds table and the caveats that matter for reading it."""
    table = full["thresholds"]
    seeds = sorted({seed for row in table.values() for seed in row["seeds"]}, key=int)
    settings = {algo: next(iter(runs.values()))["settings"]
                for algo, runs in full["runs"].items()}
    probe = full["config"]["probe"]
    probe_kind = (f"stopped {probe['contact_time_s'] * 1000:.0f} ms after first contact "
                  "(`probe.stop_rule: contact_time`)" if probe["stop_rule"] == "contact_time"
                  else "converged (`probe.stop_rule: converged`, the paper's)")
    methods = full.get("methods", full["algos"])
    lines = ["# Reinforcement learning against supervised GP policies", "",
             f"Regenerate with `{full['command'] or 'pih rl-study'}`. Training: "
             f"{', '.join(methods)} (Stable-Baselines3; lstm: sb3-contrib RecurrentPPO), seeds "
             f"{', '.join(map(str, full['seeds']))}, {full['probes']} probes each, a checkpoint "
             f"every {full['eval_every']} probes; contact model "
             f"`{full['config']['contact']['model']}`, approach "
             f"`{full['config']['approach']['mode']}`, every probe {probe_kind} (config hash "
             f"{full['config_hash']}). "
             "Every checkpoint's deterministic actor "
             f"(`policy.npz`, numpy only) runs the same {full['episodes']} known-location "
             f"episodes (evaluation seed {full['eval_seed']}).", ""]
    partial = [f"{method} seed {seed} ({run.get('probes_done', full['probes'])} of "
               f"{full['probes']} probes)" for method, runs in full["runs"].items()
               for seed, run in runs.items()
               if run.get("probes_done", full["probes"]) < full["probes"]]
    missing = [f"{m} seed {s}" for m in methods for s in map(str, full["seeds"])
               if s not in full["runs"].get(m, {})]
    if partial or missing:
        lines += ["**Partial**: " + "; ".join(
            ([f"trained short of the budget: {', '.join(partial)}"] if partial else [])
            + ([f"not started: {', '.join(missing)}"] if missing else []))
            + f". Every number below is what the committed checkpoints give; resume with "
            f"`{full['command']}`.", ""]
    for algo, s in settings.items():
        hp = ", ".join(f"{k}={v}" for k, v in s["hyperparameters"].items())
        memory = s.get("memory", "none") + (f" (k={s['history']})" if s.get("history") else "")
        lines.append(f"- {algo}: {s['workers']} worker(s); memory {memory}; {hp}.")
    lines.append("")
    if full.get("sources"):
        lines += ["Collected from the reports of the commands that trained them (each "
                  "reproduces its methods' runs):", ""]
        lines += [f"- {', '.join(t['methods'])}: `{t['command']}` (`{t['source']}`)"
                  for t in full["sources"]]
        lines.append("")
    if full["gp_source"]:
        gp_probe = full.get("gp_probe")
        lines += [f"GP policies from `{full['gp_source']}` (`pih sweep`): success against "
                  "training-set size, same protocol"
                  + (f", probes {gp_probe}" if gp_probe else "") + ".", ""]
    elif full.get("gp_file_found"):
        lines += [f"`{source}` has no rows for preset {full.get('gp_preset')!r}: RL only.", ""]
    else:
        lines += [f"`{source}` is absent (run `pih sweep configs/sweeps/sample-efficiency.yaml`"
                  "): RL only.", ""]
    notes = full.get("notes")
    if notes:
        lines += [notes.strip(), ""]
    lines += ["## Training probes needed to reach a success rate", "",
              "Training probes (RL: checkpoint; GP: training-set size) at which the evaluated "
              "success rate first reaches the threshold (\"first\"), and from which it stays "
              "there at every later point measured (\"held\"; RL curves need not be "
              "monotonic); \"not reached\" names the largest budget measured.", "",
              "| method | threshold | " + " | ".join(f"seed {s}" for s in seeds)
              + " | median |", "|---|---|" + "---|" * (len(seeds) + 1)]
    for method, row in table.items():
        for t in THRESHOLDS:
            for rule in ("first", "held"):
                cells = [_cell(row["seeds"][s][rule][str(t)], row["seeds"][s]["budget"])
                         if s in row["seeds"] else "–" for s in seeds]
                lines.append(f"| {method} | {t:.0%} {rule} | " + " | ".join(cells)
                             + f" | {_cell(row[f'median_{rule}'][str(t)], row['budget'])} |")
    lines += ["", "## Final checkpoints", "",
              "| run | training probes | success | Wilson 95 % | probes per insertion |",
              "|---|---|---|---|---|"]
    for algo, runs in full["runs"].items():
        for seed, run in runs.items():
            p = max(run["points"], key=lambda q: q["train_probes"])
            mean = p["mean_probes_success"]
            lines.append(f"| {algo} seed {seed} | {p['train_probes']} | "
                         f"{p['successes']}/{p['episodes']} | [{p['wilson_low']:.2f}, "
                         f"{p['wilson_high']:.2f}] | {'–' if mean is None else f'{mean:.2f}'} |")
    lines += diagnostics_section(full)
    lines += ppo_diagnostics_section(full)
    lines += ["", "## Reading it", "",
              "- A training probe is one env step (one GAC probe), for RL as for GP data "
              "collection; evaluation episodes are not counted (choosing a checkpoint by "
              "them would cost their probes too).",
              "- The reward is the env's: +1 on insertion, `episode.probe_cost` per probe, "
              "and a terminal failure (diverging) is charged the probes left in the budget "
              "(`episode.charge_unused_probes`), so \"move far away at once\" pays no better "
              "than failing with every probe (without that charge PPO converged there).",
              "- GP training sets are probes at uniformly drawn offsets with the true offset "
              "as label (privileged supervision); RL learns from the reward alone.", "",
              "Figure: `fig_rl_vs_gp.png`; every point with its Wilson interval: "
              "`rl_study.json`."]
    return "\n".join(lines) + "\n"


def _diagnosed_points(full: dict[str, Any], algo: str
                      ) -> Iterator[tuple[str, str, dict[str, Any], dict[str, Any]]]:
    """(method, seed, evaluated point, its checkpoint's diagnostics) for every evaluated
    checkpoint that has diagnostics of `algo` ("sac": files without an "algo" key too)."""
    for method, runs in full["runs"].items():
        for seed, run in runs.items():
            diags = {d["probes"]: d for d in run.get("diagnostics") or []
                     if d.get("algo", "sac") == algo}
            for p in run["points"]:
                if p["train_probes"] in diags:
                    yield method, seed, p, diags[p["train_probes"]]


def diagnostics_section(full: dict[str, Any]) -> list[str]:
    """Per SAC run and evaluated checkpoint: the evaluation's success and mean return beside
    what the critic believes (Q at the episodes' start, bias on the last interval's replay),
    the entropy coefficient, the actor's saturation and what the buffer holds."""
    rows = []
    for method, seed, p, d in _diagnosed_points(full, "sac"):
        q0 = (d["q_start"]["q_deterministic"] or [None])[0]
        recent = d["q_replay"]["recent"]
        ret = p.get("mean_return")
        rows.append(
            f"| {method} seed {seed} | {p['train_probes']} | "
            f"{p['successes']}/{p['episodes']} | "
            f"{'–' if ret is None else f'{ret:.3f}'} | "
            f"{'–' if q0 is None else f'{q0:.3f}'} | "
            + (f"{recent['q_mean']:.3f} / {recent['return_mean']:.3f}"
               if recent.get("n") else "–")
            + f" | {d['ent_coef']:.3g} | {d['actor']['log_std_mean']:.2f} | "
            f"{d['actor']['deterministic_at_bound_share']:.2f} | "
            f"{d['buffer']['recent']['success_share_of_ended']:.2f} | "
            f"{d['buffer']['recent']['terminal_failure_share_of_ended']:.2f} |")
    if not rows:
        return []
    return ["", "## SAC diagnostics", "",
            "At every checkpoint (`diagnostics/diag_NNNNNNNN.json` in each run folder, "
            "`learners.models.rl.sac_diagnostics`): the evaluation's success and mean env "
            "return (undiscounted), the critic's min(Q1, Q2) of the deterministic action at "
            "the episodes' first observation, the critic's mean Q on the last interval's "
            "replay transitions against the discounted return observed after them (SAC's Q is "
            "a soft value: it also counts the entropy bonus α·H of later actions), the "
            "entropy coefficient α, the actor's mean log-std on the buffer's observations, the "
            "share of its deterministic actions at the bound (|a| > 0.99), and of the "
            "training episodes ended in the last interval the share inserted and the share "
            "that failed terminally (diverged or off the plate). Returns and Q in env reward "
            "units (divided by reward_scale).", "",
            "| run | probes | success | mean return | Q(s0, π(s0)) | Q / return (replay, "
            "recent) | α | actor log-std | actions at bound | train: inserted | "
            "train: failed |", "|---|---|---|---|---|---|---|---|---|---|---|", *rows]


def ppo_diagnostics_section(full: dict[str, Any]) -> list[str]:
    """Per PPO run and evaluated checkpoint: the evaluation's success beside the policy's
    Gaussian (std, and how much of its mean lies outside the action box) and its critic."""
    rows = []
    for method, seed, p, d in _diagnosed_points(full, "ppo"):
        a, v = d["actor"], d["value"]
        ev = v["explained_variance"]
        kl = d["train"].get("approx_kl")
        rows.append(
            f"| {method} seed {seed} | {p['train_probes']} | "
            f"{p['successes']}/{p['episodes']} | "
            + " / ".join(f"{x:.2f}" for x in a["std"])
            + f" | {a['mean_abs_mean']:.2f} | {a['mean_abs_p90']:.2f} | "
            f"{a['mean_outside_box_share']:.2f} | {v['value_mean']:.3f} / "
            f"{v['return_mean']:.3f} | {'–' if ev is None else f'{ev:.2f}'} | "
            f"{'–' if kl is None else f'{kl:.4f}'} | "
            f"{d['rollout']['insertions']}/{d['rollout']['episode_starts']} |")
    if not rows:
        return []
    return ["", "## PPO diagnostics", "",
            "At every checkpoint (`diagnostics/diag_NNNNNNNN.json`, "
            "`learners.models.rl.ppo_diagnostics`), on the observations of the last rollout, "
            "in unit actions (1 = `episode.max_action_m`): the evaluation's success, the "
            "Gaussian's std per axis, the mean |μ| of its mean before the env clips it, the "
            "90th percentile of |μ|, the share of components with |μ| > 1 (outside the box), "
            "the critic's mean V against the mean λ-return (env reward units), their "
            "explained variance, SB3's approximate KL of the last update, and the rollout's "
            "insertions of the episodes started in it.", "",
            "| run | probes | success | std x / y | mean \\|μ\\| | p90 \\|μ\\| | \\|μ\\| > 1 | "
            "V / return | explained var. | approx. KL | rollout: inserted |",
            "|---|---|---|---|---|---|---|---|---|---|---|", *rows]


def plot_rl_vs_gp(rl: dict[str, dict[int, list[dict[str, Any]]]],
                  gp: dict[str, dict[int, list[dict[str, Any]]]], path: Path) -> Path:
    """Success against training probes (log x): every RL seed thin, the median over seeds
    thick; GP policies' median over seeds with markers and the pooled Wilson band."""
    from learners.reporting import figures

    plt = figures.plt
    fig, ax = plt.subplots(figsize=(10, 5))
    colours = iter(plt.rcParams["axes.prop_cycle"].by_key()["color"] * 3)
    for method, seeds in {**rl, **gp}.items():
        colour = next(colours)
        grid = sorted({p["train_probes"] for points in seeds.values() for p in points})
        rates = np.array([[next((p["success_rate"] for p in points if p["train_probes"] == x),
                                 np.nan) for x in grid] for points in seeds.values()])
        xs = np.array(grid, dtype=float)
        if method in rl:
            for row in rates:
                ax.plot(xs, row, color=colour, lw=0.6, alpha=0.4)
            ax.plot(xs, np.nanmedian(rates, axis=0), color=colour, lw=2,
                    label=f"{method} (median of {len(seeds)} seeds)")
        else:
            pooled = [(sum(p["successes"] for pts in seeds.values() for p in pts
                           if p["train_probes"] == x),
                       sum(p["episodes"] for pts in seeds.values() for p in pts
                           if p["train_probes"] == x)) for x in grid]
            from learners.evaluation.evaluate import wilson_interval

            band = np.array([wilson_interval(k, n) for k, n in pooled])
            ax.fill_between(xs, band[:, 0], band[:, 1], color=colour, alpha=0.15)
            ax.plot(xs, np.nanmedian(rates, axis=0), "o--", color=colour, lw=1.5,
                    label=f"{method} (median of {len(seeds)} seeds)")
    smallest = min((p["train_probes"] for curves in (rl, gp) for seeds in curves.values()
                    for points in seeds.values() for p in points if p["train_probes"] > 0),
                   default=1)
    ax.set_xscale("symlog", linthresh=smallest)  # linear below the first positive size
    ax.set_xlim(left=0)
    ax.set_xlabel("training probes (RL: env steps; GP: training-set size)")
    ax.set_ylabel("known-location success rate")
    ax.set_ylim(-0.02, 1.02)
    for t in THRESHOLDS:
        ax.axhline(t, color="k", lw=0.6, ls=":")
    ax.grid(alpha=0.3, which="both")
    # beside the axes: with several methods a legend inside covers the curves' late points
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    title = "RL against GP policies" if gp else \
        "RL learning curves (no sample_efficiency.json: GP not drawn)"
    ax.set_title(title)
    fig.tight_layout()
    return figures._save(fig, path)
