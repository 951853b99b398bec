"""`pih rl-search`: an Optuna hyper-parameter search per RL method, resumable from its folder.

One study per method (algorithm × memory) in `OUT/<method>/`: the Optuna storage
`optuna.db` (SQLite, Optuna's RDB storage) and one `pih train-rl` run folder per trial
(`trials/trial-NNNN/`). Every trial trains with the method's seed (`seed`, the same for every
trial, as rl-zoo does) on a fixed probe budget (`probes`, a checkpoint halfway, so a killed trial
resumes from it) and is scored by its final actor's success rate on held-out known-location
episodes (`episodes` from `eval_seed`, 2000 by default: not the evaluation seed 1000 of the
study's final curves, nor the GP sweep's collection seeds).

Resuming: trials are asked with `study.ask` and told with `study.tell`; a trial left RUNNING by
a killed process is rerun with its stored parameters (its run folder continues from its
checkpoint) before new ones are asked. On another machine (no `OUT`), a search starts from the
finished trials of the committed report (`run_search(results=...)`). The TPE sampler is
rebuilt for every new trial with seed (sampler seed, trial number), so the parameters of
trial n are a function of the trials before it, and an interrupted search continued with the
same command asks what an uninterrupted one would have.

`write_search_report` writes `rl_search.json` (space, every trial, the winners) and
`RL_SEARCH.md` into the results folder; `pih rl-study --tuned results/rl_search.json` trains
with the winners.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from peg_env.atomic_io import write_text_atomic
from peg_env.config import PegInHoleConfig

SEARCH_EVAL_SEED = 2000
SEARCH_FILE = "rl_search.json"
COMMAND_FILE = "command.txt"  # in a method's folder: the CLI line that runs its search
OPTUNA_EXTRA = "needs optuna (in the [rl] extra): pip install -e \".[rl]\""

# The search space per algorithm: name -> ("log", low, high) | ("float", low, high) |
# ("cat", [choices]). "net_width" sets net_arch [w, w]. PPO's rollout_probes divide the
# trial's checkpoint interval (half the budget, a multiple of 500), batch_size every rollout.
SPACE: dict[str, dict[str, tuple[Any, ...]]] = {
    "sac": {
        "learning_rate": ("log", 1e-4, 3e-3),
        "batch_size": ("cat", [64, 128, 256]),
        "net_width": ("cat", [32, 64, 128, 256]),
        "gamma": ("cat", [0.9, 0.95, 0.98, 0.99]),
        "target_entropy": ("float", -4.0, 0.0),
        "updates_per_probe": ("cat", [1, 2, 4]),
        "reward_scale": ("log", 0.3, 10.0),
        "max_probes_terminal": ("cat", [0, 1]),
    },
    "ppo": {
        "learning_rate": ("log", 1e-4, 3e-3),
        "batch_size": ("cat", [25, 50, 100]),
        "net_width": ("cat", [32, 64, 128, 256]),
        "gamma": ("cat", [0.9, 0.95, 0.98, 0.99]),
        "ent_coef": ("log", 1e-5, 0.05),
        "rollout_probes": ("cat", [100, 250, 500]),
        "n_epochs": ("cat", [5, 10, 20]),
        "gae_lambda": ("cat", [0.9, 0.95, 0.99]),
        "reward_scale": ("log", 0.3, 10.0),
        "max_probes_terminal": ("cat", [0, 1]),
    },
}
LSTM_SPACE: dict[str, tuple[Any, ...]] = {"lstm_hidden_size": ("cat", [32, 64, 128])}
# Dimensions a search adds only when asked (`--also-search NAME`), so that the committed
# searches, run without them, stay reproducible by their own commands. PPO's log_std_init (the
# Gaussian's starting log-std, unit actions): at SB3's 0 the std spans the action box and the
# sampled probes almost never insert (results/rl_ppo_diagnosis).
OPTIONAL_SPACE: dict[str, dict[str, tuple[Any, ...]]] = {
    "ppo": {"log_std_init": ("float", -3.0, 0.0)},
}


class SearchError(ValueError):
    """Settings the search cannot run with; raised before any trial."""


def space_for(algo: str, memory: str, also: Sequence[str] = ()) -> dict[str, tuple[Any, ...]]:
    """The method's space; `also`: names from `OPTIONAL_SPACE[algo]` to search as well."""
    out = dict(SPACE[algo])
    if memory == "lstm":
        out.update(LSTM_SPACE)
    optional = OPTIONAL_SPACE.get(algo, {})
    unknown = sorted(set(also) - set(optional))
    if unknown:
        raise SearchError(f"{algo} cannot also search {', '.join(unknown)}: it can also search "
                          f"{', '.join(sorted(optional)) or 'nothing'}")
    out.update({name: optional[name] for name in sorted(set(also))})
    return out


def distributions(space: dict[str, tuple[Any, ...]]) -> dict[str, Any]:
    from optuna.distributions import CategoricalDistribution, FloatDistribution

    out: dict[str, Any] = {}
    for name, spec in space.items():
        if spec[0] == "cat":
            out[name] = CategoricalDistribution(list(spec[1]))
        else:
            out[name] = FloatDistribution(spec[1], spec[2], log=spec[0] == "log")
    return out


def hyperparameters(params: dict[str, Any]) -> dict[str, Any]:
    """A trial's parameters as `RLSettings.hyperparameters`."""
    out = {k: v for k, v in params.items() if k != "net_width"}
    if "net_width" in params:
        out["net_arch"] = [int(params["net_width"])] * 2
    return out


def method_folder(out: Path, method: str) -> Path:
    return Path(out) / method


def _storage(folder: Path) -> str:
    return f"sqlite:///{(folder / 'optuna.db').resolve()}"


def _load_study(folder: Path, method: str, create: bool = True) -> Any:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    folder.mkdir(parents=True, exist_ok=True)
    return optuna.create_study(study_name=method, storage=_storage(folder),
                               direction="maximize", load_if_exists=True) if create else \
        optuna.load_study(study_name=method, storage=_storage(folder))


def _sampler(seed: int, number: int) -> Any:
    import numpy as np
    import optuna

    derived = int(np.random.SeedSequence([seed, number]).generate_state(1)[0] % (2**31 - 1))
    return optuna.samplers.TPESampler(seed=derived, n_startup_trials=10)


def run_trial(folder: Path, number: int, params: dict[str, Any], algo: str, memory: str,
              history: int, seed: int, probes: int, episodes: int, eval_seed: int,
              config: PegInHoleConfig, workers: int = 1,
              progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Train trial `number` to `probes` (resuming its run folder) and score its final actor on
    the held-out episodes; returns its record (also written as `trial.json` in its folder)."""
    from learners.evaluation.evaluate import evaluate_policies
    from learners.models.rl import RLSettings, train_rl

    path = folder / "trials" / f"trial-{number:04d}"
    record_path = path / "trial.json"
    if record_path.is_file():
        record = json.loads(record_path.read_text(encoding="utf-8"))
        if record.get("params") == params and record.get("probes") == probes:
            return record
    settings = RLSettings(algo, seed, workers, probes // 2, hyperparameters(params), memory,
                          history)
    start = time.perf_counter()
    run = train_rl(path / "run", probes, settings, config, progress=progress)
    got = evaluate_policies(run.config, ["rl"], "known-location", episodes, eval_seed,
                            model_path=run.policy_path, workers=1, results=path,
                            stem="heldout")
    s = got.summaries[0]
    record = {"number": number, "params": params, "probes": probes,
              "value": s["success_rate"], "successes": s["successes"],
              "episodes": s["episodes"], "mean_probes_success": s["probes_per_success"]["mean"],
              "train_wall_s": sum(h["wall_s"] for h in run.state["history"]),
              "wall_s": time.perf_counter() - start}
    write_text_atomic(record_path, json.dumps(record, indent=1))
    return record


def check_search(algo: str, memory: str, probes: int, trials: int, episodes: int,
                 also: Sequence[str] = ()) -> None:
    from learners.models.rl import RLError, RLSettings

    space_for(algo, memory, also)
    if trials < 1 or episodes < 1:
        raise SearchError(f"trials and episodes must be >= 1, got {trials}, {episodes}")
    step = 1000 if algo == "ppo" else 2
    if probes < step or probes % step:
        raise SearchError(f"probes per trial must be a positive multiple of {step} (a "
                          "checkpoint halfway" + (", a multiple of every PPO rollout searched"
                                                  if algo == "ppo" else "") + f"), got {probes}")
    try:
        RLSettings(algo, 0, 1, probes // 2, {}, memory).check(probes)
    except RLError as exc:
        raise SearchError(str(exc)) from None


def method_name(algo: str, memory: str, history: int) -> str:
    from learners.studies.rl_study import method_name as name

    return name(algo, memory, history)


def run_search(out: Path, algo: str, memory: str = "none", history: int = 4, trials: int = 30,
               probes: int = 2000, episodes: int = 50, eval_seed: int = SEARCH_EVAL_SEED,
               seed: int = 0, sampler_seed: int = 0, config: PegInHoleConfig | None = None,
               workers: int = 1, log: Callable[[str], Any] = print,
               progress: Callable[[int, int], None] | None = None, command: str = "",
               results: Path | None = None, also: Sequence[str] = ()) -> dict[str, Any]:
    """Run (or continue) the search of one method to `trials` finished trials; returns the
    method's summary (`method_summary`). `command`: the CLI line that runs it, kept in the
    method's folder (`COMMAND_FILE`) so that the report can name each method's own command.
    `results`: a folder whose report (`write_search_report`) may hold this method's finished
    trials; a study with no trials yet starts from them (`_restore`). `also`: optional
    dimensions searched as well (`OPTIONAL_SPACE`)."""
    from learners.models.rl import training_config

    check_search(algo, memory, probes, trials, episodes, also)
    config = config or training_config()
    method = method_name(algo, memory, history)
    folder = method_folder(out, method)
    settings_path = folder / "search.json"
    settings = {"algo": algo, "memory": memory, "history": history if memory == "stack" else None,
                "probes": probes, "episodes": episodes, "eval_seed": eval_seed, "seed": seed,
                "sampler_seed": sampler_seed, "workers": workers, "config": config.to_dict(),
                "config_hash": config.config_hash(), "space": space_for(algo, memory, also)}
    if settings_path.is_file():
        old = json.loads(settings_path.read_text(encoding="utf-8"))
        differs = sorted(k for k in settings if json.dumps(old.get(k), sort_keys=True)
                         != json.dumps(settings[k], sort_keys=True))
        if differs:
            raise SearchError(f"{folder} was searched with other {', '.join(differs)}; rerun "
                              "with the same options to continue it, or choose another --out")
    else:
        folder.mkdir(parents=True, exist_ok=True)
        write_text_atomic(settings_path, json.dumps(settings, indent=1, sort_keys=True))
    if command:
        write_text_atomic(folder / COMMAND_FILE, command + "\n")
    import optuna

    study = _load_study(folder, method)
    dists = distributions(settings["space"])
    if results is not None and not study.trials:
        restored = _restore(study, folder, Path(results) / SEARCH_FILE, method, settings, dists)
        if restored:
            log(f"rl-search {method}: {restored} finished trials restored from "
                f"{Path(results) / SEARCH_FILE}")
    common = (algo, memory, history, seed, probes, episodes, eval_seed, config, workers)
    for trial in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        log(f"rl-search {method}: resume trial {trial.number} (left running)")
        record = run_trial(folder, trial.number, dict(trial.params), *common,
                           progress=progress)
        study.tell(trial.number, record["value"])
    while _finished(study) < trials:
        number = len(study.trials)
        study.sampler = _sampler(sampler_seed, number)
        trial = study.ask(dists)
        log(f"rl-search {method}: trial {trial.number} ({_finished(study)} of {trials} done) "
            f"{hyperparameters(trial.params)}")
        record = run_trial(folder, trial.number, dict(trial.params), *common, progress=progress)
        study.tell(trial, record["value"])
        log(f"rl-search {method}: trial {trial.number}: {record['successes']}/"
            f"{record['episodes']} held-out insertions")
    return method_summary(folder)


def _restore(study: Any, folder: Path, report: Path, method: str, settings: dict[str, Any],
             dists: dict[str, Any]) -> int:
    """Add to an empty `study` the finished trials that `report` holds for `method`, if it
    was searched with the same settings (the worker count aside), and write their records;
    returns how many. Why: the committed report is what survives a machine that is not kept
    (an Optuna storage and run folders under runs/ are not committed), and TPE's next ask
    depends only on the finished trials' parameters and values, so the search continues as
    it would have in its own folder. The report's trials must be finished from 0 up, the last
    one possibly left running (it is asked again, with the same parameters)."""
    import optuna

    if not report.is_file():
        return 0
    earlier = json.loads(report.read_text(encoding="utf-8")).get("methods", {}).get(method)
    if not earlier:
        return 0
    same = {k: v for k, v in settings.items() if k != "workers"}
    old = {k: v for k, v in earlier["settings"].items() if k != "workers"}
    if json.dumps(old, sort_keys=True) != json.dumps(same, sort_keys=True):
        raise SearchError(f"{report} holds a search of {method} with other settings; search "
                          "with its settings (its command) or choose another --results")
    trials = sorted(earlier["trials"], key=lambda t: t["number"])
    done = [t for t in trials if t["state"] == "COMPLETE"]
    if [t["number"] for t in done] != list(range(len(done))) or len(trials) > len(done) + 1:
        raise SearchError(f"{report}'s trials of {method} are not finished from 0 up (one "
                          "left running at the end at most): it cannot be continued")
    for t in done:
        study.add_trial(optuna.trial.create_trial(params=t["params"], distributions=dists,
                                                  value=t["value"]))
        record = {"number": t["number"], "params": t["params"], "probes": settings["probes"],
                  "value": t["value"], "successes": t["successes"], "episodes": t["episodes"],
                  "mean_probes_success": t["mean_probes_success"],
                  "train_wall_s": t["train_wall_s"], "restored_from": str(report)}
        write_text_atomic(folder / "trials" / f"trial-{t['number']:04d}" / "trial.json",
                          json.dumps(record, indent=1))
    return len(done)


def _finished(study: Any) -> int:
    import optuna

    return len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)))


def method_summary(folder: Path) -> dict[str, Any]:
    """The settings, every trial (finished or not) and the best finished trial of one
    method's search folder."""
    import optuna

    settings = json.loads((folder / "search.json").read_text(encoding="utf-8"))
    method = folder.name
    study = _load_study(folder, method, create=False)
    trials = []
    for t in study.get_trials(deepcopy=False):
        record_path = folder / "trials" / f"trial-{t.number:04d}" / "trial.json"
        record = json.loads(record_path.read_text(encoding="utf-8")) \
            if record_path.is_file() else {}
        trials.append({"number": t.number, "state": t.state.name, "params": dict(t.params),
                       "hyperparameters": hyperparameters(dict(t.params)), "value": t.value,
                       "successes": record.get("successes"), "episodes": record.get("episodes"),
                       "mean_probes_success": record.get("mean_probes_success"),
                       "train_wall_s": record.get("train_wall_s")})
    done = [t for t in trials if t["state"] == optuna.trial.TrialState.COMPLETE.name]
    # the best: highest held-out success, ties to the earlier trial (Optuna's rule)
    best = max(done, key=lambda t: (t["value"], -t["number"])) if done else None
    command_path = folder / COMMAND_FILE
    command = (command_path.read_text(encoding="utf-8").strip() if command_path.is_file()
               else None)
    return {"method": method, "settings": settings, "command": command, "trials": trials,
            "finished": len(done), "best": best}


def write_search_report(out: Path, results: Path, methods: Sequence[str] | None = None,
                        target: int | None = None, command: str = "") -> dict[str, Path]:
    """`rl_search.json` and `RL_SEARCH.md` in `results` from the method folders under `out`
    (all of them, or `methods`). `target`: trials asked for, to mark a search as partial.
    A method that an earlier report in `results` holds and `out` does not (searched in
    another folder, or on another machine) is kept as that report has it. Why: a report
    written from a fresh `out` must not erase the searches it did not run."""
    out = Path(out)
    names = sorted(p.name for p in out.iterdir() if (p / "search.json").is_file()) \
        if out.is_dir() else []
    summaries = {name: method_summary(out / name) for name in names
                 if methods is None or name in methods}
    earlier = Path(results) / SEARCH_FILE
    if earlier.is_file():
        kept = json.loads(earlier.read_text(encoding="utf-8")).get("methods", {})
        summaries.update({n: s for n, s in kept.items() if n not in summaries
                          and (methods is None or n in methods)})
        summaries = dict(sorted(summaries.items()))
    missing = sorted(set(methods or ()) - set(summaries))
    if missing:
        raise SearchError(f"no search of {missing} under {out} nor in {earlier}")
    full = {"schema_version": 1, "command": command, "target_trials": target,
            "space": {n: s["settings"]["space"] for n, s in summaries.items()},
            "methods": summaries,
            "winners": {n: (s["best"]["hyperparameters"] if s["best"] else None)
                        for n, s in summaries.items()}}
    results = Path(results)
    paths = {"json": write_text_atomic(results / SEARCH_FILE, json.dumps(full, indent=1)),
             "md": write_text_atomic(results / "RL_SEARCH.md", search_markdown(full))}
    return paths


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, list):
        return "[" + ", ".join(map(str, value)) + "]"
    return str(value)


def search_markdown(full: dict[str, Any]) -> str:
    lines = ["# RL hyper-parameter search (Optuna)", "",
             "Regenerate each method with the command in its section (it resumes: finished "
             "trials are read back from the run folder). TPE sampler (10 random start-up "
             "trials), one training seed per method, every trial on a fixed probe budget and "
             "scored by its final actor's success on held-out known-location episodes (not "
             "those of the final evaluation). `results/rl_search.json` holds the space, every "
             "trial and the winners.", ""]
    for name, s in full["methods"].items():
        st = s["settings"]
        target = full.get("target_trials")
        status = (f"{s['finished']} of {target} trials done (partial; resume with its "
                  "command)" if target and s["finished"] < target else
                  f"{s['finished']} trials done")
        command = s.get("command") or (full["command"] if len(full["methods"]) == 1 else None)
        lines += [f"## {name}", "",
                  *([f"Command: `{command}`", ""] if command else []),
                  f"{status}; {st['probes']} probes per trial, training seed {st['seed']}, "
                  f"{st['episodes']} held-out episodes from seed {st['eval_seed']}; probe stop "
                  f"rule `{st['config']['probe']['stop_rule']}`"
                  + (f" ({st['config']['probe']['contact_time_s'] * 1000:.0f} ms)"
                     if st['config']['probe']['stop_rule'] == "contact_time" else "") + ".", "",
                  "Space: " + "; ".join(
                      f"{k} {v[0]} {v[1] if v[0] == 'cat' else f'[{v[1]}, {v[2]}]'}"
                      for k, v in st["space"].items()) + ".", ""]
        keys = list(st["space"])
        lines += ["| trial | state | held-out success | probes per insertion | "
                  + " | ".join(keys) + " |", "|---|---|---|---|" + "---|" * len(keys)]
        for t in sorted(s["trials"], key=lambda t: (-(t["value"] if t["value"] is not None
                                                      else -1), t["number"])):
            value = "–" if t["value"] is None else f"{t['successes']}/{t['episodes']}"
            mean = t["mean_probes_success"]
            mean_s = "–" if mean is None or (isinstance(mean, float) and math.isnan(mean)) \
                else f"{mean:.2f}"
            mark = " (best)" if s["best"] and t["number"] == s["best"]["number"] else ""
            lines.append(f"| {t['number']}{mark} | {t['state'].lower()} | {value} | {mean_s} | "
                         + " | ".join(_fmt(t["params"].get(k)) for k in keys) + " |")
        lines.append("")
    return "\n".join(lines)
