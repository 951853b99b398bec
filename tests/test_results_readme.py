"""results/README.md is assembled from the studies' JSON files, never edited by hand."""

from __future__ import annotations

import json
from pathlib import Path

from learners.evaluation.evaluate import wilson_interval
from learners.reporting.results_readme import (
    FILTER_ROWS,
    grasp_claim,
    per_row_section,
    render,
    variants_section,
)

RESULTS = Path(__file__).resolve().parents[1] / "results"


def test_the_committed_readme_is_what_the_committed_study_files_render() -> None:
    """A number in results/README.md that no study file holds (a hand edit, or a study rerun
    without rewriting the README) fails here."""
    assert (RESULTS / "README.md").read_text(encoding="utf-8") == render(RESULTS)


def _cell(successes: int, episodes: int = 200) -> dict:
    return {"successes": successes, "episodes": episodes, "success_rate": successes / episodes,
            "wilson95": list(wilson_interval(successes, episodes))}


def _row(nominal: int, matched: int, randomized: int, analytic: int = 10) -> dict:
    row = {"analytic": _cell(analytic), "spiral": _cell(100)}
    for training, k in (("nominal", nominal), ("matched", matched), ("randomized", randomized)):
        row[f"gp-sign ({training})"] = _cell(k)
        row[f"gp-regression ({training})"] = _cell(k // 2)
    return row


def test_the_grasp_claim_sentence_follows_the_numbers() -> None:
    learned = "\n".join(grasp_claim({"grasp-shift": _row(20, 199, 30),
                                     "grasp-offset": _row(20, 150, 30),
                                     "grasp-random": _row(20, 20, 30)}))
    assert "on grasp-shift the claim holds where the paper tested it" in learned
    assert "on grasp-offset the claim does not hold even in its narrow form" in learned
    assert "100 % [97, 100] (gp-sign)" in learned  # grasp-shift's matched cell, 199/200
    assert "is not learned from one quasi-static wrench" in learned
    older = "\n".join(grasp_claim({"grasp-offset": _row(20, 150, 30),
                                   "grasp-random": _row(20, 20, 195)}))  # no grasp-shift row
    assert "grasp-shift" not in older
    assert "on grasp-offset the claim does not hold" in older
    assert "Even a grasp error re-drawn every episode is tolerated" in older


def test_a_table_kept_from_before_a_physics_change_says_so_above_its_numbers() -> None:
    """A variants.json marked `stale` (kept until its rerun) is flagged before the table; a
    regenerated one, which `pih variants` writes without the key, is not."""
    table = {"episodes": 200, "slow_episodes": 200, "cells": {"nominal": _row(200, 200, 190)},
             "support": {}}
    fresh = variants_section(table)
    assert not any("Not yet regenerated" in line for line in fresh)
    kept = variants_section({**table, "stale": "computed at commit abc1234"})
    flag = next(i for i, line in enumerate(kept) if "Not yet regenerated" in line)
    assert "computed at commit abc1234" in kept[flag]
    assert flag < next(i for i, line in enumerate(kept) if line.startswith("| variant |"))
    assert kept[:flag] + kept[flag + 2:] == fresh  # the flag and its blank line, nothing else


def test_sample_efficiency_pools_seeds_and_finds_the_size_that_suffices() -> None:
    from learners.reporting.results_readme import pooled_by_size, sample_efficiency_section

    rows = [{"policy": "gp-sign", "train_probes": n, "seed": s, "episodes": 100,
             "successes": k, "success_rate": k / 100, "mean_probes_success": 3.0}
            for n, ks in ((50, (80, 95)), (100, (92, 99)), (200, (99, 100)), (400, (100, 99)))
            for s, k in enumerate(ks)]
    pooled = pooled_by_size(rows)["gp-sign"]
    assert pooled[100]["successes"] == 191 and pooled[100]["episodes"] == 200
    text = "\n".join(sample_efficiency_section({"rows": rows}))
    assert "| gp-sign | 175/200, 3.00 | 191/200, 3.00 |" in text
    # seed 0 first reaches 90 % at 100, seed 1 at 50; 99 % at 200 and 100 (medians 75, 150)
    assert "- gp-sign: 90% first at 75, held from 75; 99% first at 150, held from 150." in text
    rows[-1]["success_rate"] = 0.5  # seed 1 falls back below at 400: 99 % no longer held
    text = "\n".join(sample_efficiency_section({"rows": rows}))
    assert "99% first at 150, held from not within 400." in text


def test_rl_section_reports_thresholds_and_the_protocol_evaluations() -> None:
    from learners.reporting.results_readme import rl_section

    row = {"budget": 10000, "median_first": {"0.9": 3000.0, "0.99": None},
           "median_held": {"0.9": 6000.0, "0.99": None}}
    study = {"command": "pih rl-study", "episodes": 100, "eval_every": 1000, "probes": 10000,
             "thresholds": {"rl-sac": row}, "config": {"contact": {"model": "fast"},
                                                        "approach": {"mode": "hover"}},
             "runs": {"sac": {"0": {"folder": "runs/rl/sac-seed0", "points": [
                 {"train_probes": 1000, "successes": 90, "episodes": 100},
                 {"train_probes": 2000, "successes": 99, "episodes": 100},
                 {"train_probes": 3000, "successes": 99, "episodes": 100}]}}}}
    text = "\n".join(rl_section(study, {"known-location": None, "moving-hole": None}))
    assert "| rl-sac | 3000 | 6000 | not within 10000 | not within 10000 |" in text
    assert "sac seed 0 at 2000 training probes, 99/100" in text  # the first of the tie
    assert "reproduce protocols" not in text  # nothing evaluated: nothing claimed
    evaluation = {"summaries": [_cell(78, 80)]}
    text = "\n".join(rl_section(study, {"known-location": evaluation, "moving-hole": None}))
    assert "- known-location: 78/80 [0.91, 0.99]" in text and "moving-hole:" not in text
    assert "--model runs/rl/sac-seed0/policies/policy_00002000.npz" in text


def test_contact_filter_section_states_the_target_row_by_row() -> None:
    from learners.reporting.results_readme import contact_filter_section

    def row(preset, successes):
        return {"preset": preset, "policy": "contact-filter", "successes": successes,
                "episodes": 200, "success_rate": successes / 200, "wilson_low": 0.9,
                "wilson_high": 1.0, "mean_probes_success": 3.0}

    table = {"spec": {"name": "contact-filter-table", "grid": {"probes": [1200]},
                      "evaluate": {"episodes": 200, "seed": 0}},
             "rows": [row(None, 200), row("tilted", 190), row("tight-0.2", 195)]}
    text = "\n".join(contact_filter_section(table, None, None))
    assert "| tilted | 190/200 [0.90, 1.00] | 3.00 |" in text
    assert "| tight-0.2 | 195/200" in text  # a preset name, not a file stem
    assert "below it in 1 of 3 rows (tilted)." in text  # 195/200 = 97.5 % meets it
    assert "(1200 probes of the randomized draws" in text
    # a guarded variant's table: its column beside the default's, totals and rows at target
    variant = {"spec": {"name": "contact-filter-ramped-table",
                        "policies": ["contact-filter-ramped"]},
               "rows": [{**row(None, 199), "policy": "contact-filter-ramped"},
                        {**row("tilted", 196), "policy": "contact-filter-ramped"}]}
    text = "\n".join(contact_filter_section(table, None, None, [variant]))
    assert "| row | contact-filter | contact-filter-ramped |" in text
    assert "| tilted | 190/200 [0.90, 1.00] | 196/200 [0.90, 1.00] |" in text
    assert "| tight-0.2 | 195/200 [0.90, 1.00] | – |" in text
    assert "| total | 585 | 395 |" in text
    assert "contact-filter 2, contact-filter-ramped 2 of 3." in text


def _summary(successes: int) -> dict:
    return {"episodes": 200, "successes": successes, "success_rate": successes / 200,
            "wilson95": list(wilson_interval(successes, 200)),
            "probes_per_success": {"mean": 3.5}}


def test_the_row_by_row_section_names_the_rows_below_the_target_and_those_not_run() -> None:
    full = {row: _summary(200) for row in FILTER_ROWS}
    short = {**full, "grasp-offset": _summary(194)}
    del short["tilted"]
    text = "\n".join(per_row_section({"contact-filter-a": full, "contact-filter-b": short}))
    assert "- contact-filter-a, target 97.5% in every row: met in all 11 rows run." in text
    assert ("- contact-filter-b, target 97.5% in every row: below it in grasp-offset; "
            "not run: tilted.") in text
    assert "| grasp-offset | 200/200 [0.98, 1.00] (3.50) | 194/200" in text
    assert "| total | 2200/2200 | 1994/2000 |" in text


def test_further_seeds_of_a_row_are_reported_pooled_with_the_first() -> None:
    first = {row: _summary(200) for row in FILTER_ROWS}
    first["randomized"] = _summary(196)
    further = {1: {"contact-filter-a": {"randomized": _summary(193), "tilted": _summary(200)}},
               2: {"contact-filter-a": {"randomized": _summary(198)}}}
    text = "\n".join(per_row_section({"contact-filter-a": first}, further))
    assert ("- contact-filter-a on randomized's further episodes: seed 1 193/200, seed 2 "
            "198/200; pooled with seed 0 587/600, 97.83% (at or above the target).") in text
    assert ("- contact-filter-a on tilted's further episodes: seed 1 200/200; pooled with "
            "seed 0 400/400, 100.00% (at or above the target).") in text
    only = "\n".join(per_row_section({"contact-filter-a": first},
                                       {1: {"contact-filter-a": {"randomized": _summary(193)}}}))
    assert "389/400, 97.25% (below the target)" in only


def test_a_sweep_table_has_a_row_per_preset_and_a_column_per_policy() -> None:
    from learners.reporting.results_readme import sweep_tables

    def row(preset, policy, successes):
        return {"preset": preset, "policy": policy, "successes": successes, "episodes": 20,
                "wilson_low": 0.5, "wilson_high": 1.0}

    data = {"spec": {"name": "some-ablation", "evaluate": {"episodes": 20}},
            "rows": [row(None, "a", 3), row(None, "b", 20), row("tilted", "b", 19),
                     row("configs/extrapolation/hole-tilt-4deg.yaml", "a", 7)]}
    text = "\n".join(sweep_tables((("What it buys", data), ("Absent", None))))
    assert "What it buys (`pih sweep configs/sweeps/some-ablation.yaml`, 20 episodes" in text
    assert "| row | a | b |" in text
    assert "| nominal | 3/20 [0.50, 1.00] | 20/20 [0.50, 1.00] |" in text
    assert "| tilted | – | 19/20 [0.50, 1.00] |" in text
    assert "| hole-tilt-4deg | 7/20 [0.50, 1.00] | – |" in text
    assert "Absent" not in text


def test_a_policy_off_its_training_draws_is_read_from_its_records(tmp_path) -> None:
    from learners.reporting.results_readme import extrapolation_section

    assert extrapolation_section(tmp_path, "contact-filter-a") == []
    case = tmp_path / "contact_filter_a" / "extrapolation" / "hole-tilt-4deg"
    case.mkdir(parents=True)
    (case / "eval_known-location_contact-filter-a.json").write_text(
        json.dumps({"summaries": [_summary(98)]}), encoding="utf-8")
    text = "\n".join(extrapolation_section(tmp_path, "contact-filter-a"))
    assert "| hole-tilt-4deg | 98/200 [0.42, 0.56] | 3.50 |" in text
    assert "grasp-tilt-3deg" not in text  # a case without records is left out
    assert "`results/contact_filter_a/extrapolation/`" in text
