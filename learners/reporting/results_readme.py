"""results/README.md: every study's numbers next to the paper's, assembled from the JSON each
study command writes (`pih reproduce`: numbers.json, `pih variants`: variants.json, `pih sweep`:
sample_efficiency.json, `pih rl-study`: rl_study.json). Each command rewrites the README when it
finishes, so every measured number in it (counts, rates and intervals, accuracies, RMSEs, sizes,
times, force ranges, support shares) comes from a file a command wrote, and a study that has
not been run is simply absent.

Written here as literals, and so not following a change of config or protocols: the paper's
numbers (`PAPER`; Table I's 0.97 and 1.0 a second time in its row format); the setup described
in the Table II notes (1 mm capture radius, 20 mm error range, π(1 mm)²/(20 mm)² ≈ 0.8 %, "in
80", the 2 mm unit step, the camera's (4, −3) mm bias and 1.5 mm noise, the 15 mm divergence
rule and 7.5 mm spiral bound, the analytic size estimate's 1.4-1.7×); the sensor-noise σ
(0.2 N, 0.01 N·m, `reproduce.NOISE`); the grasp rows' 3 mm and 2°; and the thresholds the text
judges by (97.5 % for clearance >= 0.2 mm, 90 % for the grasp claim, 0.5 and the 0.25 chance
level for edge contact).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from learners.evaluation.evaluate import markdown_table
from learners.evaluation.thresholds import THRESHOLDS, gp_curves, threshold_table
from peg_env.atomic_io import write_text_atomic

PAPER = {"gpc_accuracy": {"x": 0.97, "y": 1.0},
         "known-location": {"gp-sign": (79, 80), "lfd": (0, 80)},
         "moving-hole": {"gp-sign": (48, 50), "lfd": (0, 50)}}


def _load(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8")) if path.exists() else None


def render(results: Path) -> str:
    """The README of a results folder, from whichever study files it holds."""
    lines: list[str] = []
    numbers = _load(results / "numbers.json")
    if numbers is not None:
        lines += reproduce_section(numbers)
    else:
        lines += ["# Results", "", "`pih reproduce` has not been run into this folder.", ""]
    variants = _load(results / "variants.json")
    if variants is not None:
        lines += variants_section(variants)
    table = _load(results / "contact_filter_table.json")
    if table is not None:
        guarded = [t for t in (_load(results / f"contact_filter_{v}_table.json")
                               for v in GUARDED_VARIANTS) if t is not None]
        lines += contact_filter_section(table, _load(results / "contact_filter_ablation.json"),
                                        _load(results / "contact_filter_extrapolation.json"),
                                        guarded)
    per_row = {policy: _row_records(results, policy) for policy in PER_ROW_POLICIES}
    if any(per_row.values()):
        again = {seed: {policy: _row_records(results, policy, f"seed{seed}")
                        for policy in PER_ROW_POLICIES} for seed in _further_seeds(results)}
        lines += per_row_section({p: rows for p, rows in per_row.items() if rows},
                                 {seed: {p: rows for p, rows in by_policy.items() if rows}
                                  for seed, by_policy in again.items()})
    lines += sweep_tables((("What each input of contact-filter-calibrated buys",
                            _load(results / "contact_filter_calibrated_ablation.json")),))
    lines += extrapolation_section(results, "contact-filter-calibrated")
    sensor = _load(results / "sensor_robustness.json")
    if sensor is not None:
        lines += sensor_section(sensor)
    efficiency = _load(results / "sample_efficiency.json")
    if efficiency is not None:
        lines += sample_efficiency_section(efficiency)
    rl = _load(results / "rl_study.json")
    if rl is not None:
        lines += rl_section(rl, {protocol: _load(results / RL_EVAL_DIR / f"eval_{protocol}_rl.json")
                                 for protocol in ("known-location", "moving-hole")})
    return "\n".join(lines) + "\n"


TARGET_RATE = 0.975  # issue 20: every row of clearance >= 0.2 mm
# The contact filter's guarded variants with a table of their own (contact_filter_<v>_table.json)
GUARDED_VARIANTS = ("cautious", "ramped")


# Contact-filter policies measured by one `pih evaluate` run per row, not by a sweep: their
# records sit in results/contact_filter_<suffix>/<row>/eval_known-location_<policy>.json.
PER_ROW_POLICIES = ("contact-filter-chord", "contact-filter-calibrated")
FILTER_ROWS = ("base", "tilted", "grasp-shift", "grasp-offset", "grasp-random", "soft-wrist",
               "friction", "real-sensor", "tight-0.2", "tight-0.2-chamfer", "randomized")


def _row_label(row: str) -> str:
    """A per-row record folder's row as the tables name it (`base` is the nominal row)."""
    return "nominal" if row == "base" else row


def _wilson_cell(summary: dict[str, Any]) -> str:
    """successes/episodes [Wilson 95 % interval] of an evaluation summary."""
    lo, hi = summary["wilson95"]
    return f"{summary['successes']}/{summary['episodes']} [{lo:.2f}, {hi:.2f}]"


def _further_seeds(results: Path) -> list[int]:
    """The seeds of the further sets of episodes the per-row policies' rows were run on: the
    `seed<N>` subfolders of their records (`_records_folder`; seed 0 is the folder itself)."""
    return sorted({int(d.name[4:]) for policy in PER_ROW_POLICIES
                   for d in _records_folder(results, policy).glob("seed*")
                   if d.is_dir() and d.name[4:].isdigit() and int(d.name[4:]) > 0})


def _records_folder(results: Path, policy: str) -> Path:
    """Where `policy`'s per-row records sit: results/contact_filter_<suffix>/."""
    return results / ("contact_filter_" + policy.removeprefix("contact-filter-"))


def _row_records(results: Path, policy: str, subfolder: str = "") -> dict[str, dict[str, Any]]:
    """`policy`'s known-location summary per row, from its per-row records (rows missing
    are left out); `subfolder`: a further set of episodes (e.g. "seed1")."""
    folder = _records_folder(results, policy) / subfolder
    out = {}
    for row in FILTER_ROWS:
        data = _load(folder / row / f"eval_known-location_{policy}.json")
        if data is not None:
            out[row] = data["summaries"][0]
    return out


def per_row_section(per_row: dict[str, dict[str, dict[str, Any]]],
                    further: dict[int, dict[str, dict[str, dict[str, Any]]]] | None = None
                    ) -> list[str]:
    """The contact-filter policies run row by row (`PER_ROW_POLICIES`): successes with the
    Wilson 95 % interval and probes per insertion, each against the target; and the rows
    run again on further sets of 200 episodes (`further`: per seed, per policy, per row;
    records in a `seed<N>/` subfolder), pooled with seed 0's."""
    policies = list(per_row)
    lines = ["## The contact filter, row by row: " + ", ".join(policies), "",
             "One `pih evaluate --policy POLICY --config ROW --episodes 200 --seed 0 --set "
             "approach.mode=hover --model results/contact_filter/model_nominal.json` per row "
             "(the tight rows with their own fits), the records in "
             "`results/contact_filter_<suffix>/ROW/`; method and mechanism: "
             "`CONTACT_FILTER.md`. Success with Wilson 95 % interval (probes per insertion):",
             "", "| row | " + " | ".join(policies) + " |", "|---|" + "---|" * len(policies)]

    def cell(s: dict[str, Any] | None) -> str:
        if s is None:
            return "–"
        return f"{_wilson_cell(s)} ({s['probes_per_success']['mean']:.2f})"

    for row in FILTER_ROWS:
        lines.append(f"| {_row_label(row)} | "
                     + " | ".join(cell(per_row[p].get(row)) for p in policies) + " |")
    lines += ["| total | " + " | ".join(
        f"{sum(s['successes'] for s in per_row[p].values())}/"
        f"{sum(s['episodes'] for s in per_row[p].values())}" for p in policies) + " |", ""]
    for p in policies:
        rows = per_row[p]
        below = [_row_label(r) for r, s in rows.items() if s["success_rate"] < TARGET_RATE]
        missing = [_row_label(r) for r in FILTER_ROWS if r not in rows]
        verdict = (f"below it in {', '.join(below)}" if below
                   else f"met in all {len(rows)} rows run")
        lines.append(f"- {p}, target {TARGET_RATE:.1%} in every row: {verdict}"
                     + (f"; not run: {', '.join(missing)}." if missing else "."))
    further = further or {}
    for p in dict.fromkeys(p for by_policy in further.values() for p in by_policy):
        for row in FILTER_ROWS:
            runs = [(seed, by_policy[p][row]) for seed, by_policy in further.items()
                    if row in by_policy.get(p, {})]
            if not runs:
                continue
            each = ", ".join(f"seed {seed} {s['successes']}/{s['episodes']}"
                             for seed, s in runs)
            first = per_row.get(p, {}).get(row)
            pooled = ""
            if first is not None:
                k = first["successes"] + sum(s["successes"] for _, s in runs)
                n = first["episodes"] + sum(s["episodes"] for _, s in runs)
                side = "at or above" if k >= TARGET_RATE * n else "below"
                pooled = f"; pooled with seed 0 {k}/{n}, {k / n:.2%} ({side} the target)"
            lines.append(f"- {p} on {_row_label(row)}'s further episodes: {each}{pooled}.")
    return lines + [""]


#: The extrapolation cases (configs/extrapolation/<name>.yaml): tilts off the training draws.
EXTRAPOLATION_CASES = ("hole-tilt-2deg", "hole-tilt-4deg", "grasp-tilt-3deg")


def extrapolation_section(results: Path, policy: str) -> list[str]:
    """`policy` off its training draws, from its per-case records
    (results/contact_filter_<suffix>/extrapolation/<case>/); nothing if it has none."""
    folder = _records_folder(results, policy) / "extrapolation"
    found = {case: data["summaries"][0] for case in EXTRAPOLATION_CASES
             if (data := _load(folder / case / f"eval_known-location_{policy}.json"))}
    if not found:
        return []
    lines = [f"{policy} off the training draws (one `pih evaluate --policy {policy} --config "
             "configs/extrapolation/CASE.yaml --episodes 100 --seed 0 --set approach.mode=hover "
             "--model results/contact_filter/model_nominal.json` per case, the records in "
             f"`results/{folder.relative_to(results).as_posix()}/`):",
             "", "| case | success | probes per insertion |", "|---|---|---|"]
    for case, s in found.items():
        lines.append(f"| {case} | {_wilson_cell(s)} | {s['probes_per_success']['mean']:.2f} |")
    return lines + [""]


def _cell(row: dict[str, Any]) -> str:
    return (f"{row['successes']}/{row['episodes']} [{row['wilson_low']:.2f}, "
            f"{row['wilson_high']:.2f}]")


def contact_filter_section(table: dict[str, Any], ablation: dict[str, Any] | None,
                           extrapolation: dict[str, Any] | None,
                           guarded: list[dict[str, Any]] | None = None) -> list[str]:
    """The contact filter (issue 20) from its sweeps: success per row against the target,
    its guarded variants on the same episodes (`guarded`: their tables), what each input
    buys, and off its training draws."""
    name = _preset_name
    ev = table["spec"]["evaluate"]
    rows = [r for r in table["rows"] if r["policy"] == "contact-filter"]
    below = [name(r["preset"]) for r in rows if r["success_rate"] < TARGET_RATE]
    lines = ["## The contact filter: tilted contact from a sequence of probes", "",
             f"`pih sweep configs/sweeps/contact-filter.yaml` (`CONTACT_FILTER_TABLE.md`; "
             f"method, recipe and the mechanism of the misses: `CONTACT_FILTER.md`): "
             f"{ev['episodes']} known-location episodes per row (seed {ev['seed']}, the "
             f"variants table's), one policy fitted by one recipe "
             f"({table['spec']['grid']['probes'][0]} probes of the randomized draws at the "
             "row's CAD geometry); it reads the wrench and the robot's "
             "own pose only. Success with Wilson 95 % interval, mean probes per insertion:", "",
             "| row | contact-filter | probes |", "|---|---|---|"]
    for r in rows:
        probes = r["mean_probes_success"]
        lines.append(f"| {name(r['preset'])} | {_cell(r)} | "
                     f"{'–' if probes is None else f'{probes:.2f}'} |")
    lines += ["", f"- Target ({TARGET_RATE:.1%} in every row): "
                  + (f"below it in {len(below)} of {len(rows)} rows ({', '.join(below)})."
                     if below else f"met in all {len(rows)} rows."), ""]
    if guarded:
        # (policy, its rows by preset): the default first, then each variant's table
        columns = [("contact-filter", {r["preset"]: r for r in rows}),
                   *((t["spec"]["policies"][0], {r["preset"]: r for r in t["rows"]})
                     for t in guarded)]
        lines += ["The guarded variants on the same episodes (" + ", ".join(
                      f"`pih sweep configs/sweeps/{policy}.yaml`" for policy, _ in columns[1:])
                  + "; not the default, `CONTACT_FILTER.md` says why):", "",
                  "| row | " + " | ".join(p for p, _ in columns) + " |",
                  "|---|" + "---|" * len(columns)]
        for r in rows:
            lines.append(f"| {name(r['preset'])} | " + " | ".join(
                _cell(by[r["preset"]]) if r["preset"] in by else "–"
                for _, by in columns) + " |")
        lines += ["| total | " + " | ".join(
                      str(sum(r["successes"] for r in by.values())) for _, by in columns)
                  + " |", "",
                  "- Rows at the target: " + ", ".join(
                      f"{policy} {sum(r['success_rate'] >= TARGET_RATE for r in by.values())}"
                      for policy, by in columns) + f" of {len(rows)}.", ""]
    return lines + sweep_tables((("What each input buys", ablation),
                                 ("Off the training draws", extrapolation)))


def _preset_name(preset: str | None) -> str:
    """A sweep row's preset as the tables name it: null is nominal, a file its stem."""
    if preset is None:
        return "nominal"
    return Path(preset).stem if preset.endswith(".yaml") else preset  # tight-0.2 stays


def sweep_tables(tables: Sequence[tuple[str, dict[str, Any] | None]]) -> list[str]:
    """One table per (title, sweep aggregate) given: a row per preset, a column per policy,
    successes with the Wilson 95 % interval; a missing aggregate is left out."""
    lines: list[str] = []
    for title, data in tables:
        if data is None:
            continue
        e = data["spec"]["evaluate"]
        policies = list(dict.fromkeys(r["policy"] for r in data["rows"]))
        presets = list(dict.fromkeys(r["preset"] for r in data["rows"]))
        by = {(r["preset"], r["policy"]): r for r in data["rows"]}
        source = data["spec"]["name"]
        lines += [f"{title} (`pih sweep configs/sweeps/{source}.yaml`, {e['episodes']} "
                  "episodes per cell):", "",
                  "| row | " + " | ".join(policies) + " |", "|---|" + "---|" * len(policies)]
        for preset in presets:
            lines.append(f"| {_preset_name(preset)} | " + " | ".join(
                _cell(by[(preset, p)]) if (preset, p) in by else "–" for p in policies) + " |")
        lines.append("")
    return lines


#: The sensor study's columns: the closed form, then each GP trained the old and the new way.
SENSOR_POLICIES = ("analytic", "gp-sign (std)", "gp-sign (floor)", "gp-regression (std)",
                   "gp-regression (floor)")


def sensor_table(rows: list[dict[str, Any]], label: Any, first: str = "sensor") -> list[str]:
    """One row per condition of `pih sensor-study` (`label(row)` names it), one column per
    `SENSOR_POLICIES`: successes/episodes and the Wilson 95 % interval."""
    keys = list(dict.fromkeys(r["condition"] for r in rows))
    by = {(r["condition"], r["policy"]): r for r in rows}
    named = {r["condition"]: r for r in rows}

    lines = [f"| {first} | " + " | ".join(SENSOR_POLICIES) + " |",
             "|---|" + "---|" * len(SENSOR_POLICIES)]
    for k in keys:
        lines.append(f"| {label(named[k])} | " + " | ".join(
            _wilson_cell(by[(k, p)]) if (k, p) in by else "–" for p in SENSOR_POLICIES) + " |")
    return lines


def below_target(rows: list[dict[str, Any]], policy: str) -> list[str]:
    """The conditions under which `policy` inserts less than the 97.5 % target."""
    return [r["condition"] for r in rows
            if r["policy"] == policy and r["success_rate"] < TARGET_RATE]


def sensor_section(aggregate: dict[str, Any]) -> list[str]:
    """The GPs under every sensor preset, trained the old way and with the input floor
    (`pih sensor-study`'s sensor_robustness.json)."""
    s = aggregate["settings"]
    rows = [r for r in aggregate["rows"] if r["axis"] == "preset"]
    lines = ["## The GPs under a real sensor", "",
             "`pih sensor-study` (`SENSOR_ROBUSTNESS.md`, `fig_sensor_robustness.png`): gp-sign "
             f"and gp-regression trained on {s['probes']} noise-free nominal probes, with the "
             "inputs scaled by their training std alone (**std**, the scaling before issue 21) or "
             "by the std with a floor of 0.01 N and 0.001 N·m, leaving out components that vary "
             "less (**floor**, the default of every other GP here), evaluated under each sensor "
             "preset (known-location, hover start, fast contact model):", "",
             *sensor_table(rows, lambda r: r["condition"], first="preset")]
    for policy in ("gp-sign (floor)", "gp-regression (floor)"):
        low = below_target(rows, policy)
        lines += ["", f"- {policy}: {TARGET_RATE:.1%} or more under "
                  + ("every preset." if not low else f"every preset but {', '.join(low)}.")]
    return [*lines, ""]


def write_results_readme(results: Path) -> Path:
    path = results / "README.md"
    write_text_atomic(path, render(results))
    return path


def _rate(summary: dict[str, Any]) -> str:
    return f"{summary['successes']}/{summary['episodes']}"


def reproduce_section(numbers: dict[str, Any]) -> list[str]:
    """Our numbers next to the paper's, with one sentence each on where they differ and why
    (from `pih reproduce`'s numbers.json)."""
    sizes = numbers["sizes"]
    ev = numbers["evaluations"]
    by = {p: {s["policy"]: s for s in ev[p]} for p in ev}
    tr = numbers["train"]
    lines = [
        "# Results: pih against Jha et al. (2022)",
        "",
        f"The sections down to the transient study come from `{numbers['command']}` "
        f"(this run: {numbers['wall_time_s'] / 60:.1f} min on {numbers['machine']['platform']},"
        f" Python {numbers['machine']['python']}, config hash {numbers['config_hash']}); "
        "each later section names the command that wrote it.",
        f"Sizes: {sizes['probes']} probes, {sizes['known_location_episodes']} known-location and "
        f"{sizes['moving_hole_episodes']} moving-hole episodes per policy.",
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
        f"{sizes['rmse_models']} models on random splits of {sizes['rmse_subset']} probes "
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
    return lines


RL_EVAL_DIR = "rl_eval"  # `pih evaluate --policy rl --results results/rl_eval`
GRASP_ROWS = ("grasp-offset", "grasp-random")
TRAINED = ("nominal", "matched", "randomized")


def _best(row: dict[str, Any], training: str) -> tuple[str, dict[str, Any]]:
    """The better of gp-sign and gp-regression trained on `training` (name, summary); ("", {})
    in a table written before that column existed."""
    if f"gp-sign ({training})" not in row:
        return "", {}
    name = max(("gp-sign", "gp-regression"),
               key=lambda p: row[f"{p} ({training})"]["success_rate"])
    return name, row[f"{name} ({training})"]


def _pct(summary: dict[str, Any]) -> str:
    lo, hi = summary["wilson95"]
    return f"{100 * summary['success_rate']:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"


def variants_section(table: dict[str, Any]) -> list[str]:
    """What `pih variants` shows, and what its grasp-error rows say about the paper's claim."""
    cells = table["cells"]
    oracle = all("oracle" in row for row in cells.values())
    lines = ["## Task variants", "",
             f"`pih variants` ({table['episodes']} known-location episodes per cell, "
             f"{table['slow_episodes']} for lfd and spiral; `VARIANTS.md`, `fig_variants.png`). "
             "Best GP policy by training data, success with Wilson 95 % interval"
             + ("; the oracle knows where the peg tip is (a ceiling, not a method)" if oracle
                else "") + ":", "",
             # a table kept from before a physics change, until its rerun, says so
             *([f"**Not yet regenerated:** {table['stale']}", ""] if table.get("stale") else []),
             "| variant | analytic | best GP, nominal-trained | best GP, matched (trained on "
             "the variant) | best GP, randomized-trained | spiral |" + (" oracle |" if oracle
                                                                        else ""),
             "|---|---|---|---|---|---|" + ("---|" if oracle else "")]
    for variant, row in cells.items():
        gp = [f"{_pct(s)} ({name})" if name else "–"
              for name, s in (_best(row, t) for t in TRAINED)]
        lines.append(f"| {variant} | {_pct(row['analytic'])} | " + " | ".join(gp)
                     + f" | {_pct(row['spiral'])} |"
                     + (f" {_pct(row['oracle'])} |" if oracle else ""))
    lines.append("")
    if oracle:
        worst = min(cells, key=lambda v: cells[v]["oracle"]["success_rate"])
        floor = cells[worst]["oracle"]
        lines.append("- The physics allows insertion on every variant: the oracle "
                     + (f"inserts every episode of every row ({floor['episodes']} each)"
                        if floor["successes"] == floor["episodes"] else
                        f"does worst on {worst}, {_pct(floor)}")
                     + ". What the policies miss is lost in reading the wrench or in "
                     "stepping, not to jamming or the capture radius.")
    edge = edge_contact_variants(table)
    if edge:
        share = [table["support"][v]["along_offset"] for v in edge]
        lines.append(f"- Edge contact (`VARIANTS.md`, where the peg rests): on {', '.join(edge)} "
                     "a tilt, of the hole or of the peg in the gripper, makes the flat face "
                     "touch with one edge point, so the support lies where the tilt puts it, "
                     f"not along the offset (along it in {min(share):.2f}-{max(share):.2f} of "
                     "the probes; 0.25 is chance). The moment then carries the tilt, and one "
                     "quasi-static wrench says little about the offset.")
    if all(v in cells and "gp-sign (matched)" in cells[v] for v in GRASP_ROWS):
        lines += grasp_claim(cells)
    wide = [v for v in cells if not v.startswith("tight-0.05")]
    below = [v for v in wide if _best(cells[v], "randomized")[1]["success_rate"] < 0.975]
    lines += [f"- Target: the best randomized-trained policy reaches 97.5 % on every variant "
              f"with clearance >= 0.2 mm. Below it: {len(below)} of {len(wide)} "
              f"({', '.join(below) or 'none'})."]
    # the contact filter's column (reporting sits below studies, so not variants.filter_columns)
    for policy in [c for c in dict.fromkeys(c for row in cells.values() for c in row)
                   if c.startswith("contact-filter")]:
        rows = {v: row[policy] for v, row in cells.items() if policy in row}
        short = [f"{v} {s['successes']}/{s['episodes']}" for v, s in rows.items()
                 if s["success_rate"] < TARGET_RATE]
        lines.append(f"- {policy} (one policy, one recipe; `VARIANTS.md`'s last column): "
                     + (f"below the target in {', '.join(short)}" if short else
                        f"at or above the target in all {len(rows)} rows it covers") + ".")
    return lines + [""]


def edge_contact_variants(table: dict[str, Any]) -> list[str]:
    """Variants whose probes rest on the tilt's edge point (at least half of the tilted ones)
    rather than along the offset (under half), from `learners.studies.support`'s statistics."""
    return [v for v, s in table.get("support", {}).items()
            if s["along_tilt"] >= 0.5 and s["along_offset"] < 0.5]


def grasp_claim(cells: dict[str, dict[str, Any]]) -> list[str]:
    """The paper: the method works "even when the axis of the peg is not aligned with the F/T
    sensor". The rows say how far that holds: a fixed grasp error (a calibration error, the
    same in training and test: "matched"), offset alone (grasp-shift, if in the table) and
    offset with a 2° tilt (grasp-offset), and one re-drawn every episode (grasp-random)."""
    drawn = cells["grasp-random"]
    fixed_rows = [v for v in ("grasp-shift", "grasp-offset") if v in cells]
    drawn_best = max((_best(drawn, t) for t in TRAINED), key=lambda b: b[1]["success_rate"])
    lines = ["- The paper's claim that its method works \"even when the axis of the peg is not "
             "aligned with the F/T sensor\", tested on the grasp-error rows:"]
    holds = {}
    for variant in fixed_rows:
        row = cells[variant]
        nominal_cell, matched = _best(row, "nominal"), _best(row, "matched")
        holds[variant] = matched[1]["wilson95"][0] >= 0.9
        what = ("peg axis 3 mm off the sensor axis, parallel" if variant == "grasp-shift" else
                "3 mm off and tilted 2° in the gripper")
        lines.append(
            f"  - {variant} ({what}, fixed): trained on a centred peg {_pct(nominal_cell[1])} "
            f"({nominal_cell[0]}); the closed form, calibrated for a centred peg, "
            f"{_pct(row['analytic'])}; trained on probes taken with this grasp (matched, the "
            f"paper's setting: it trained on its own robot's grasp) {_pct(matched[1])} "
            f"({matched[0]}).")
    lines.append(f"  - grasp-random (up to 3 mm and 2°, re-drawn every episode), best of any "
                 f"training: {_pct(drawn_best[1])} ({drawn_best[0]}).")
    for variant, ok in holds.items():
        lines.append(
            f"  - So on {variant} the claim " + (
                "holds where the paper tested it: a grasp error the training data shares is "
                "learned." if ok else
                "does not hold even in its narrow form: the matched interval lies below 90 %."))
    lines.append("  - A grasp error that changes from episode to episode is not learned from one "
                 "quasi-static wrench either." if drawn_best[1]["wilson95"][1] < 0.9 else
                 "  - Even a grasp error re-drawn every episode is tolerated by the best policy.")
    return lines


def pooled_by_size(rows: list[dict[str, Any]]) -> dict[str, dict[int, dict[str, Any]]]:
    """Sweep rows pooled over seeds: policy -> training probes -> successes, episodes, the
    per-seed success rates and the mean probes per insertion (over successful episodes)."""
    out: dict[str, dict[int, dict[str, Any]]] = {}
    for row in rows:
        cell = out.setdefault(row["policy"], {}).setdefault(
            int(row["train_probes"]), {"successes": 0, "episodes": 0, "rates": [],
                                       "probe_sum": 0.0})
        cell["successes"] += row["successes"]
        cell["episodes"] += row["episodes"]
        cell["rates"].append(row["success_rate"])
        if row["mean_probes_success"] is not None:
            cell["probe_sum"] += row["mean_probes_success"] * row["successes"]
    for sizes in out.values():
        for cell in sizes.values():
            cell["mean_probes"] = (cell["probe_sum"] / cell["successes"]
                                   if cell["successes"] else None)
    return {p: dict(sorted(sizes.items())) for p, sizes in out.items()}


def sample_efficiency_section(aggregate: dict[str, Any]) -> list[str]:
    """How many training probes the GP policies need (`pih sweep` sample-efficiency spec)."""
    pooled = pooled_by_size(aggregate["rows"])
    seeds = sorted({row["seed"] for row in aggregate["rows"]})
    sizes = sorted({size for by in pooled.values() for size in by})
    lines = ["## Sample efficiency: how many probes the method needs", "",
             f"`pih sweep configs/sweeps/sample-efficiency.yaml` (`SAMPLE_EFFICIENCY.md`, "
             f"`fig_sample_efficiency.png`): known-location success, pooled over seeds "
             f"{', '.join(map(str, seeds))}, and mean probes per insertion, against the size "
             "of the training set.", "",
             "| policy | " + " | ".join(f"{n} probes" for n in sizes) + " |",
             "|---|" + "---|" * len(sizes)]
    for policy, by in pooled.items():
        cells = []
        for n in sizes:
            c = by.get(n)
            cells.append("–" if c is None else f"{c['successes']}/{c['episodes']}"
                         + ("" if c["mean_probes"] is None else f", {c['mean_probes']:.2f}"))
        lines.append(f"| {policy} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("Training probes at which each seed's success first reaches and from which "
                 "it holds each threshold (`learners.evaluation.thresholds`, the RL "
                 "comparison's rule; median over seeds):")
    lines.append("")
    for policy, row in threshold_table(gp_curves(aggregate)).items():
        reach = [f"{t:.0%} first at {_probes(row['median_first'][str(t)], row['budget'])}, "
                 f"held from {_probes(row['median_held'][str(t)], row['budget'])}"
                 for t in THRESHOLDS]
        lines.append(f"- {policy}: {reach[0]}; {reach[1]}.")
    return [*lines, ""]


def _probes(value: float | None, budget: int) -> str:
    return f"not within {budget}" if value is None else f"{value:.0f}"


def _rl_partial(study: dict[str, Any]) -> str:
    """' Partial: ...' when runs are short of the budget or seeds were not started."""
    done = [run.get("probes_done", study["probes"]) for runs in study["runs"].values()
            for run in runs.values()]
    started = sum(len(runs) for runs in study["runs"].values())
    wanted = len(study.get("methods", study["runs"])) * len(study.get("seeds", [None]))
    if (not done or min(done) >= study["probes"]) and started >= wanted:
        return ""
    return (f" **Partial**: {started} of {wanted} runs started, trained to "
            f"{min(done, default=0)}-{max(done, default=0)} of {study['probes']} probes "
            "(see `RL.md`).")


def _stop_rule_sets(config: dict[str, Any]) -> str:
    """The --set options of an RL study's probe stop rule (none for converged probes)."""
    probe = config.get("probe", {})
    if probe.get("stop_rule", "converged") == "converged":
        return ""
    return (f" --set probe.stop_rule={probe['stop_rule']} --set probe.contact_time_s="
            f"{probe['contact_time_s']}")


def best_rl_checkpoint(study: dict[str, Any]) -> dict[str, Any]:
    """The checkpoint with the highest success on the study's episodes (fewest training
    probes on a tie), with the path of its policy file."""
    points = [{"algo": algo, "seed": seed, "folder": run["folder"], **point}
              for algo, runs in study["runs"].items() for seed, run in runs.items()
              for point in run["points"]]
    best = max(points, key=lambda p: (p["successes"], -p["train_probes"]))
    return {**best, "policy": f"{best['folder']}/policies/policy_{best['train_probes']:08d}.npz"}


def rl_section(study: dict[str, Any], protocols: dict[str, Any]) -> list[str]:
    """RL against the GP policies (`pih rl-study`: RL.md, fig_rl_vs_gp.png), and the best RL
    run's final policy on both protocols when it has been evaluated into rl_eval/."""
    lines = ["## Reinforcement learning against the GP policies", "",
             f"`{study['command']}` (`RL.md`, `fig_rl_vs_gp.png`): training probes each method "
             f"needs before its success on the same {study['episodes']} known-location episodes "
             "first reaches / holds 90 % and 99 % (median over seeds; RL: checkpoints every "
             f"{study['eval_every']} probes, budget {study['probes']}; GP: training-set size)."
             + _rl_partial(study),
             "", "| method | 90 % first | 90 % held | 99 % first | 99 % held |",
             "|---|---|---|---|---|"]
    for method, row in study["thresholds"].items():
        lines.append(f"| {method} | " + " | ".join(
            _probes(row[f"median_{rule}"][t], row["budget"])
            for t in ("0.9", "0.99") for rule in ("first", "held")) + " |")
    lines.append("")
    best = best_rl_checkpoint(study)
    lines += [f"Best RL checkpoint on those episodes: {best['algo']} seed {best['seed']} at "
              f"{best['train_probes']} training probes, {best['successes']}/{best['episodes']}"
              " (the final checkpoints are in `RL.md`)."]
    evaluated = {p: e for p, e in protocols.items() if e is not None}
    if evaluated:
        lines += [f"On the reproduce protocols' episodes (seed 0, which it was not selected "
                  f"on), in its own config (contact `{study['config']['contact']['model']}`, "
                  f"approach `{study['config']['approach']['mode']}`), beside the GP policies' "
                  f"rows of Table II above (`pih evaluate --policy rl --model "
                  f"{best['policy']} --protocol P --set contact.model="
                  f"{study['config']['contact']['model']} --set approach.mode="
                  f"{study['config']['approach']['mode']}"
                  + _stop_rule_sets(study['config'])
                  + f" --results results/{RL_EVAL_DIR}`):",
                  ""]
        for protocol, evaluation in evaluated.items():
            s = evaluation["summaries"][0]
            lines.append(f"- {protocol}: {_rate(s)} "
                         f"[{s['wilson95'][0]:.2f}, {s['wilson95'][1]:.2f}]")
    lines.append("")
    return lines
