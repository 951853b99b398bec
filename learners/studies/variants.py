"""`pih variants`: every policy on every task variant, the table that tells methods apart.

Policies: lfd, analytic, spiral, the privileged oracle (a ceiling: it knows where the peg tip
is, so what it cannot insert fails on the physics, not on reading the wrench), and gp-sign /
gp-regression three times: with a model trained on nominal probes, with one trained on
randomized probes (`peg_env/presets/randomized.yaml`: every per-episode draw together), and
with one trained on probes of the variant itself ("matched": a calibration error the training
data shares, the fair test of the paper's claim that the method needs no careful calibration;
for nominal and randomized it is that row's own model). Each cell is the known-location
protocol under that variant with the wrist placed at the hover pose.

The grid is a sweep spec (`configs/sweeps/variants.yaml`) run on the sweep engine
(`learners.studies.sweep`): content-addressed stages that resume, Ray or local processes, a cluster
with `address`. This module turns the sweep's cells into the table, adds each model's held-out
accuracy on each variant's probes and where the peg rests (`learners.studies.support`), and writes
`VARIANTS.md`, `variants.json` and `fig_variants.png`.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from learners.reporting.results_readme import write_results_readme
from learners.runtime.versions import software_versions
from learners.studies.support import support_statistics
from learners.studies.sweep import MATCHED, SweepSpec, cell_outcome, expand, parse_spec, run_sweep
from peg_env.atomic_io import write_text_atomic
from peg_env.config import PegInHoleConfig, build_config

SPEC_PATH = Path(__file__).resolve().parents[2] / "configs" / "sweeps" / "variants.yaml"
VARIANTS = ("nominal", "tilted", "grasp-shift", "grasp-offset", "grasp-random", "soft-wrist",
            "friction", "real-sensor", "tight-0.2", "tight-0.2-chamfer", "tight-0.05",
            "tight-0.05-chamfer", "randomized")
PLAIN_POLICIES = ("lfd", "analytic", "spiral", "oracle")
GP_POLICIES = ("gp-sign", "gp-regression")
TRAININGS = ("nominal", "randomized", "matched")


def variant_config(name: str, **overrides: Any) -> PegInHoleConfig:
    return build_config(None if name == "nominal" else name, **overrides)


def column_names(cells: dict[str, dict[str, Any]] | None = None) -> list[str]:
    """The table's columns: the baselines, the GPs by training, then the contact filter's
    (issue 20: named by its spec's policy, fitted by its own recipe, randomized@cad) when
    some row of `cells` has it (its spec covers the rows of clearance >= 0.2 mm only)."""
    columns = [*PLAIN_POLICIES, *(f"{p} ({t})" for t in TRAININGS for p in GP_POLICIES)]
    extra = dict.fromkeys(c for row in (cells or {}).values() for c in row if c not in columns)
    return columns + list(extra)


def filter_columns(cells: dict[str, dict[str, Any]]) -> list[str]:
    """The contact filter's columns of `cells`: those past the baselines and the GPs."""
    return column_names(cells)[len(column_names()):]


def _name(preset: str | None) -> str:
    """A grid preset as a variant (or training) name: null is the nominal task."""
    return "nominal" if preset is None else preset


def variants_spec(spec_path: str | Path = SPEC_PATH, *, episodes: int | None = None,
                  probes: int | None = None, seed: int | None = None,
                  variants: Sequence[str] | None = None, config: str | None = None,
                  overrides: dict[str, Any] | None = None) -> SweepSpec:
    """The variants sweep spec, with what `pih variants` lets a user change: episodes per
    cell, probes per training set, the seed of trainings and episodes, the rows, the base
    config and `--set` overrides (dotted keys)."""
    import yaml

    data = yaml.safe_load(Path(spec_path).read_text(encoding="utf-8"))
    if episodes is not None:
        data["evaluate"]["episodes"] = episodes
    if seed is not None:
        data["evaluate"]["seed"] = seed
        data["grid"]["seed"] = [seed]
    if probes is not None:
        data["grid"]["probes"] = [probes]
    if variants is not None:
        unknown = sorted(set(variants) - {_name(p) for p in data["grid"]["preset"]})
        if unknown:
            raise ValueError(f"unknown variants {unknown}; expected some of "
                             f"{[_name(p) for p in data['grid']['preset']]}")
        data["grid"]["preset"] = [None if v == "nominal" else v for v in variants]
    if config is not None:
        data["config"] = config
    data["set"] = {**(data.get("set") or {}), **(overrides or {})}
    return parse_spec(data, str(spec_path))


def run_variant_table(results: Path, spec: SweepSpec | None = None, out: Path | None = None,
                      workers: int | None = None, backend: str | None = None,
                      address: str | None = None, stage: Callable[[str], Any] = print,
                      command: str = "", filter_spec: SweepSpec | None = None
                      ) -> dict[str, Any]:
    """Run the variants sweep (resuming what `out` holds) and, with `filter_spec`, the
    contact filter's sweep on the rows both list, then write `results/VARIANTS.md`,
    `variants.json` and `fig_variants.png` from their cells."""
    spec = spec or variants_spec()
    done = run_sweep(spec, out, workers=workers, backend=backend, address=address,
                     stage=stage, log=stage, command=command)
    root = done.root
    assert root is not None
    cells, models, datasets = table_cells(spec, root)
    if filter_spec is not None:
        add_filter_column(cells, filter_spec, filter_folder(out), workers, backend, address,
                          stage, command)
    variants = list(cells)
    stage("variants: each model's held-out accuracy on each variant's probes")
    seed = spec.seeds[0]
    accuracy = {variant: {training: model_accuracy(models[(variant, training)],
                                                   datasets[variant], seed)
                          for training in TRAININGS if (variant, training) in models}
                for variant in variants if variant in datasets}
    geometries = {variant: variant_config(variant).geometry for variant in datasets}
    support = {variant: support_statistics(datasets[variant], g.peg_radius_m, g.peg_length_m)
               for variant, g in geometries.items()}
    table = {"episodes": spec.episodes, "slow_episodes": spec.episodes,
             "probes": spec.probes[0], "seed": seed, "cells": cells,
             "discriminating": discriminating_variants(cells),
             "model_accuracy": accuracy, "support": support, "versions": software_versions()}
    write_variant_table(results, table)
    return table


def write_variant_table(results: Path, table: dict[str, Any]) -> None:
    """`variants.json`, `VARIANTS.md`, `fig_variants.png` and the results README from `table`."""
    from learners.reporting import figures

    results.mkdir(parents=True, exist_ok=True)
    write_text_atomic(results / "variants.json", json.dumps(table, indent=1, default=float))
    write_text_atomic(results / "VARIANTS.md", variants_report(table))
    figures.plot_variants(table["cells"], column_names(table["cells"]),
                          results / "fig_variants.png")
    write_results_readme(results)


def filter_folder(out: Path | None) -> Path | None:
    """The contact filter's sweep folder beside the variants sweep's `out` (None: the filter
    spec's default, runs/sweeps/<its name>)."""
    return None if out is None else out.with_name(out.name + "-filter")


def add_filter_column(cells: dict[str, dict[str, Any]], filter_spec: SweepSpec,
                      out: Path | None, workers: int | None = None, backend: str | None = None,
                      address: str | None = None, stage: Callable[[str], Any] = print,
                      command: str = "") -> None:
    """Run the contact filter's sweep on the rows of `cells` its spec lists and put its policy's
    summary into each (a column named by the policy; any earlier filter column is dropped, so
    the table holds one)."""
    for column in filter_columns(cells):
        for row in cells.values():
            row.pop(column, None)
    rows = [p for p in filter_spec.presets if _name(p) in cells]
    if not rows:
        return
    chosen = parse_spec({**filter_spec.to_dict(),
                         "grid": {**filter_spec.to_dict()["grid"], "preset": rows},
                         "results": None}, filter_spec.source)
    filtered = run_sweep(chosen, out, workers=workers, backend=backend, address=address,
                         stage=stage, log=stage, command=command)
    assert filtered.root is not None
    for cell in expand(chosen):
        outcome = cell_outcome(cell, filtered.root)
        if outcome is not None:
            summary = outcome["summaries"][0]
            cells[_name(cell.preset)][summary["policy"]] = summary


def refresh_filter_column(results: Path, filter_spec: SweepSpec, out: Path | None = None,
                          workers: int | None = None, backend: str | None = None,
                          address: str | None = None, stage: Callable[[str], Any] = print,
                          command: str = "") -> dict[str, Any]:
    """Replace the contact filter's column of the table in `results/variants.json` with
    `filter_spec`'s, keeping every other column as recorded there; rewrite the table's files.
    Why: the filter's column changes as its policy does, and the other columns take about 2 h
    on 2 cores to recompute (`run_variant_table` does both)."""
    path = results / "variants.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist: run pih variants without "
                                "--filter-only first")
    table = json.loads(path.read_text(encoding="utf-8"))
    add_filter_column(table["cells"], filter_spec, filter_folder(out), workers, backend,
                      address, stage, command)
    table["filter_versions"] = software_versions()  # the other columns keep their "versions"
    write_variant_table(results, table)
    return table


def table_cells(spec: SweepSpec, root: Path) -> tuple[dict[str, dict[str, Any]],
                                                        dict[tuple[str, str], Path],
                                                        dict[str, Path]]:
    """From a finished variants sweep: per variant, per column, the policy's summary; the
    model file of each (variant, training); each variant's own training set (its matched
    training's probes)."""
    labels = {None: "nominal", MATCHED: "matched", "none": None}
    cells: dict[str, dict[str, Any]] = {}
    models: dict[tuple[str, str], Path] = {}
    datasets: dict[str, Path] = {}
    for cell in expand(spec):
        variant = _name(cell.preset)
        outcome = cell_outcome(cell, root)
        if outcome is None:
            raise RuntimeError(f"variants: cell {cell.folder} has not finished")
        training = labels.get(cell.train, cell.train)
        row = cells.setdefault(variant, {})
        for summary in outcome["summaries"]:
            name = summary["policy"] if training is None else f"{summary['policy']} ({training})"
            row[name] = summary
        if cell.training is not None:
            folder = root / "cells" / cell.training.folder
            models[(variant, training)] = folder / cell.training.model_file
            if cell.train == MATCHED:
                datasets[variant] = folder / "collect.npz"
    return cells, models, datasets


def model_accuracy(model_path: Path, dataset_path: Path, seed: int) -> dict[str, float]:
    """How well a model reads a variant's wrench: sign accuracy (mean over x, y) and RMSE (m)
    on the held-out contact probes of that variant's training set (the split `train_model`
    uses with this seed, so a matched model is scored only on probes it did not see)."""
    from learners.data.collect import load_dataset
    from learners.data.splits import split_indices
    from learners.models.gp import MisalignmentModel

    data = load_dataset(dataset_path)
    mask = data.contact_mask
    _, test = split_indices(int(mask.sum()), 0.25, seed)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*loading anyway.*")
        model = MisalignmentModel.load(model_path, force=True)
    m = model.evaluate(data.wrench[mask][test], data.offset[mask][test])
    return {"sign_accuracy": (m["sign_acc_x"] + m["sign_acc_y"]) / 2,
            "rmse_m": float(np.hypot(m["rmse_x"], m["rmse_y"]) / np.sqrt(2)),
            "mean_std_m": (m["mean_std_x"] + m["mean_std_y"]) / 2, "n": m["n"]}


def _separated(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """The two Wilson intervals do not overlap."""
    return a["wilson95"][1] < b["wilson95"][0] or b["wilson95"][1] < a["wilson95"][0]


def discriminating_variants(cells: dict[str, dict[str, dict[str, Any]]]) -> list[str]:
    """Variants on which the nominal-trained GP's interval is separated from the
    randomized-trained one's or from the analytic baseline's (either direction)."""
    out = []
    for variant, row in cells.items():
        for policy in GP_POLICIES:
            nominal = row[f"{policy} (nominal)"]
            if _separated(nominal, row[f"{policy} (randomized)"]) or \
                    _separated(nominal, row["analytic"]):
                out.append(variant)
                break
    return out


def variants_report(table: dict[str, Any]) -> str:
    columns = column_names(table["cells"])
    lines = ["# Every policy on every task variant", "",
             f"Regenerate with `pih variants` ({table['episodes']} known-location episodes per "
             f"cell, {table['slow_episodes']} for lfd and spiral; models trained on "
             f"{table['probes']} probes, seed {table['seed']}). A cell is successes/episodes "
             "and the Wilson 95 % interval."]
    filters = filter_columns(table["cells"])
    if filters:
        lines += ["", f"The last column, {', '.join(filters)}, is issue 20's contact filter: "
                      "its own sweep spec and fit (the randomized draws at the row's CAD "
                      "geometry), on the rows of clearance >= 0.2 mm; `pih variants "
                      "--filter-only` recomputes it alone."]
    lines += ["", "| variant | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    for variant, row in table["cells"].items():
        entries = []
        for column in columns:
            s = row.get(column)
            if s is None:  # a column whose spec does not cover this row
                entries.append("–")
                continue
            lo, hi = s["wilson95"]
            entries.append(f"{s['successes']}/{s['episodes']} [{lo:.2f}, {hi:.2f}]")
        lines.append(f"| {variant} | " + " | ".join(entries) + " |")
    found = table["discriminating"]
    lines += ["", f"Variants on which the nominal-trained GP's interval is separated from the "
                  f"randomized-trained one's or from the analytic baseline's: {len(found)} "
                  f"({', '.join(found) or 'none'}).", "",
              "Probes per success (mean) and failure reasons are in `variants.json`."]
    if "model_accuracy" in table:
        lines += ["", "## Why: how well each model reads each variant's wrench", "",
                  "Held-out probes of each variant (a quarter of its training set, unseen by its "
                  "matched model): direction-sign accuracy (mean of x and y; 0.5 is chance), "
                  "RMSE and mean predictive std of the offset regressors (mm). gp-regression "
                  "falls back to sign steps when the std exceeds its bound.", "",
                  "| variant | " + " | ".join(f"{t}: sign acc, RMSE, std" for t in TRAININGS)
                  + " |", "|---|" + "---|" * len(TRAININGS)]
        for variant, row in table["model_accuracy"].items():
            lines.append(f"| {variant} | " + " | ".join(
                f"{a['sign_accuracy']:.2f}, {1e3 * a['rmse_m']:.2f}, {1e3 * a['mean_std_m']:.2f}"
                for a in (row[t] for t in TRAININGS)) + " |")
    if "support" in table:
        lines += ["", "## Why: where the peg rests", "",
                  "From each variant's training probes in contact "
                  "(`learners.studies.support`): the support point (centre of pressure) "
                  "solved from M = r × F, its median distance "
                  "from the peg's axis in peg radii (1 = on the face's edge), the fraction of "
                  "probes whose support lies within 45° of the offset's direction (what the "
                  "policies read; 0.25 is chance), and of the tilted ones the fraction at the "
                  "edge point a tilt makes touch first. The oracle column is the ceiling: it "
                  "knows where the tip is.", "",
                  "| variant | probes | support radius / peg radius | along the offset | "
                  "at the tilt's edge | oracle |", "|---|---|---|---|---|---|"]
        for variant, s in table["support"].items():
            tilt = "–" if np.isnan(s["along_tilt"]) else f"{s['along_tilt']:.2f}"
            oracle = table["cells"][variant].get("oracle")
            lines.append(f"| {variant} | {s['probes']:.0f} | {s['support_radius_fraction']:.2f} "
                         f"| {s['along_offset']:.2f} | {tilt} | "
                         + (f"{oracle['successes']}/{oracle['episodes']}" if oracle else "–")
                         + " |")
    return "\n".join(lines) + "\n"
