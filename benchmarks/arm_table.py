"""Table II on the Panda (issue 22): every policy, both protocols, the paper's episode counts,
from one command, resumable per (protocol, row).

`python -m benchmarks.arm_table [--work runs/arm_table] [--results results/arm]` runs, in one
process (one worker: this machine is shared):

1. when a row first needs one, a GP training set of 1,200 probes (seed 0) and its model
   (`pih train` defaults), three in all:
   `nominal` on the arm with the hole at its nominal position (what `pih collect --config panda`
   collects), `region` on the arm with the hole drawn per probe over the moving-hole protocol's
   12 x 10 cm region (`pih collect --hole-region 0.12 0.10`), and `wrist` on the Cartesian
   wrist (the transfer rows, evaluated with `force`: the model's config hash is the wrist's);
2. each row of `ROWS` under each protocol with `evaluate_policies` (seed 0, one worker), one
   results file per (protocol, row) in WORK/cells/: a finished cell is read back, not rerun;
3. RESULTS/TABLE_II.md and .json: one line per row, both protocols side by side.

The contact filter uses the committed `results/contact_filter/model_nominal.json` (fitted on
the wrist at the nominal geometry; the arm's geometry is the same). `--episodes N` caps both
protocols' counts (a cost estimate); the default is the protocols' own, 80 and 50.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

from learners.data.collect import collect_once, uniform_plan
from learners.evaluation.evaluate import PROTOCOLS, ProtocolConfig, evaluate_policies
from learners.models.train import save_trained, train_model
from peg_env.atomic_io import write_text_atomic
from peg_env.config import PegInHoleConfig, build_config

ROOT = Path(__file__).resolve().parents[1]
PROBES = 1200  # count, per GP training set (paper: 1,200)
FILTER_MODEL = ROOT / "results" / "contact_filter" / "model_nominal.json"

# row label: (policy, model: None | a `MODELS` key | "filter", trained for another config)
ROWS: dict[str, tuple[str, str | None, bool]] = {
    "analytic": ("analytic", None, False),
    "lfd": ("lfd", None, False),
    "spiral": ("spiral", None, False),
    "oracle": ("oracle", None, False),
    "contact-filter": ("contact-filter", "filter", False),
    "gp-sign (nominal)": ("gp-sign", "nominal", False),
    "gp-regression (nominal)": ("gp-regression", "nominal", False),
    "gp-sign (region)": ("gp-sign", "region", False),
    "gp-regression (region)": ("gp-regression", "region", False),
    "gp-sign (wrist)": ("gp-sign", "wrist", True),
    "gp-regression (wrist)": ("gp-regression", "wrist", True),
}


# What runs first: gp-regression trained at the nominal hole, then the same policy trained over
# the moving-hole region (the comparison that says why the protocols differ on the arm), then
# gp-sign both ways, the oracle's ceiling, the baselines (the costliest last), the transfer rows.
RUN_ORDER = ("gp-regression (nominal)", "gp-regression (region)", "gp-sign (nominal)",
             "gp-sign (region)", "oracle", "spiral", "contact-filter", "analytic", "lfd",
             "gp-sign (wrist)", "gp-regression (wrist)")


def model_specs(region: ProtocolConfig) -> dict[str, tuple[PegInHoleConfig,
                                                           tuple[float, float] | None]]:
    """Training set name: (config it is collected under, hole region in m or None)."""
    arm = build_config("panda")
    return {"nominal": (arm, None), "region": (arm, (region.region_x_m, region.region_y_m)),
            "wrist": (build_config(), None)}


def trained_model(work: Path, name: str, protocols: ProtocolConfig, log: Any
                  ) -> dict[str, Any]:
    """Collect and train the `model_specs` set `name` unless its model file exists (a killed
    collection resumes from its chunks); return its held-out metrics and collection time."""
    config, region = model_specs(protocols)[name]
    model_path = work / f"model_{name}.npz"
    metrics_path = work / f"model_{name}.json"
    if not model_path.exists():
        start = time.perf_counter()
        plan = uniform_plan(config, PROBES, seed=0, hole_region_m=region)
        dataset = collect_once(plan, work / f"probes_{name}.npz", workers=1, resume=True)
        collect_s = time.perf_counter() - start
        model, metrics = train_model(dataset)
        save_trained(model, metrics, dataset, model_path)
        write_text_atomic(metrics_path, json.dumps(
            {"collect_s": collect_s, "hole_region_m": region,
             **{k: v for k, v in metrics.items() if isinstance(v, int | float)}}, indent=1))
        log(f"model {name}: collected in {collect_s:.0f} s, RMSE x "
            f"{metrics['rmse_x'] * 1e3:.2f} y {metrics['rmse_y'] * 1e3:.2f} mm")
    metrics_out: dict[str, Any] = json.loads(metrics_path.read_text(encoding="utf-8"))
    return metrics_out


def _cell_stem(protocol: str, label: str) -> str:
    return f"{protocol}_{label.replace(' ', '').replace('(', '@').replace(')', '')}"


def finished_cell(work: Path, protocol: str, label: str, episodes: int
                  ) -> dict[str, Any] | None:
    """The summary of a (protocol, row) that has run with these episodes, else None."""
    cell = work / "cells" / f"{_cell_stem(protocol, label)}.json"
    if not cell.exists():
        return None
    summary: dict[str, Any] = json.loads(cell.read_text(encoding="utf-8"))["summaries"][0]
    return summary if summary["episodes"] == episodes else None


def run_cell(work: Path, protocol: str, label: str, episodes: int,
             protocols: ProtocolConfig) -> dict[str, Any]:
    """One (protocol, row): its summary, from WORK/cells/ if it has run with these episodes."""
    done = finished_cell(work, protocol, label, episodes)
    if done is not None:
        return done
    policy, model, force = ROWS[label]
    stem = _cell_stem(protocol, label)
    cell = work / "cells" / f"{stem}.json"
    model_path = FILTER_MODEL if model == "filter" else (
        None if model is None else work / f"model_{model}.npz")
    start = time.perf_counter()
    got = evaluate_policies(build_config("panda"), [policy], protocol, episodes, seed=0,
                            protocols=protocols, model_path=model_path, force=force, workers=1,
                            results=work / "cells", stem=stem)
    summary = got.summaries[0] | {"wall_s": time.perf_counter() - start}
    write_text_atomic(cell, json.dumps({"summaries": [summary]} | {
        k: v for k, v in json.loads(cell.read_text(encoding="utf-8")).items()
        if k != "summaries"}, indent=1))
    return summary


def _cell_text(s: dict[str, Any] | None) -> str:
    if s is None:
        return "not run | | | "
    lo, hi = s["wilson95"]
    failures = ", ".join(f"{k} {v}" for k, v in s["failures"].items()) or "none"
    wall = f"{s['wall_s']:.0f}" if "wall_s" in s else ""
    return (f"{s['successes']}/{s['episodes']} [{lo:.2f}, {hi:.2f}] | "
            f"{s['peak_force_n']['mean']:.0f} | {failures} | {wall}")


def where(region: list[float] | None) -> str:
    """Where a training set's hole stood."""
    if region is None:
        return "hole at its nominal position"
    return f"hole drawn per probe over {region[0] * 1e2:g} x {region[1] * 1e2:g} cm"


def write_table(results: Path, cells: dict[tuple[str, str], dict[str, Any]],
                models: dict[str, dict[str, Any]], command: str) -> None:
    """TABLE_II.md (one line per row, both protocols) and TABLE_II.json (every summary)."""
    lines = [f"# Table II on the Panda\n\nCommand: `{command}` (benchmarks/arm_table.py).\n",
             "Successes with the Wilson 95 % interval, mean peak force reported by the sensor, "
             "failures by reason, and the cell's wall time on this shared 2-core machine (one "
             f"process, nice {os.nice(0)}).\n",
             "| row | known-location | peak N mean | failures | wall s | moving-hole | "
             "peak N mean | failures | wall s |", "|---|---|---|---|---|---|---|---|---|"]
    for label in ROWS:
        lines.append(f"| {label} | " + " | ".join(
            _cell_text(cells.get((p, label))) for p in PROTOCOLS) + " |")
    lines += ["", "GP training sets (1,200 probes, seed 0; held-out RMSE and sign accuracy):",
              ""]
    for name, m in models.items():
        lines.append(f"- {name}: RMSE x {m['rmse_x'] * 1e3:.2f} y {m['rmse_y'] * 1e3:.2f} mm, "
                     f"sign accuracy {m['sign_acc_x']:.3f} / {m['sign_acc_y']:.3f}, "
                     f"{where(m['hole_region_m'])}, collected in {m['collect_s']:.0f} s")
    write_text_atomic(results / "TABLE_II.md", "\n".join(lines) + "\n")
    write_text_atomic(results / "TABLE_II.json", json.dumps(
        {"command": command, "models": models,
         "cells": [{"row": label, **s} for (_, label), s in cells.items()]}, indent=1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("runs/arm_table"))
    parser.add_argument("--results", type=Path, default=Path("results/arm"))
    parser.add_argument("--episodes", type=int, default=0, help="cap per protocol (estimate)")
    parser.add_argument("--rows", nargs="*", default=list(RUN_ORDER), choices=list(ROWS),
                        help="rows to run, in this order (the table shows every finished one)")
    args = parser.parse_args()
    protocols = ProtocolConfig()
    args.work.mkdir(parents=True, exist_ok=True)

    def log(text: str) -> None:
        print(f"{time.strftime('%H:%M:%S')} {text}", flush=True)

    models: dict[str, dict[str, Any]] = {}
    counts = {p: min(protocols.default_episodes(p), args.episodes or 10**9) for p in PROTOCOLS}
    args.results.mkdir(parents=True, exist_ok=True)
    command = "python -m benchmarks.arm_table" + (
        f" --episodes {args.episodes}" if args.episodes else "")

    def refresh() -> None:  # the table of every finished cell, rewritten after each one
        cells = {(p, label): s for label in ROWS for p in PROTOCOLS
                 if (s := finished_cell(args.work, p, label, counts[p])) is not None}
        for name in model_specs(protocols):
            if (args.work / f"model_{name}.json").exists():
                models[name] = json.loads((args.work / f"model_{name}.json").read_text("utf-8"))
        write_table(args.results, cells, models, command)

    for label in args.rows:  # row by row, both protocols: an interrupted run leaves whole rows
        model = ROWS[label][1]
        if model in model_specs(protocols) and model not in models:
            models[model] = trained_model(args.work, model, protocols, log)
        for protocol in PROTOCOLS:
            summary = run_cell(args.work, protocol, label, counts[protocol], protocols)
            log(f"{protocol} {label}: {summary['successes']}/{summary['episodes']}"
                + (f" in {summary['wall_s']:.0f} s" if "wall_s" in summary else ""))
            refresh()
    refresh()
    log(f"wrote {args.results / 'TABLE_II.md'}")


if __name__ == "__main__":
    main()
