"""`pih variants` bookkeeping on hand-made summaries (the physics of each variant is tested in
tests/test_variants.py; a real end-to-end table is too slow for a unit test)."""

from __future__ import annotations

import json
from pathlib import Path

from learners.evaluation.evaluate import wilson_interval
from learners.studies.variants import (
    column_names,
    discriminating_variants,
    variant_config,
    variants_report,
)


def _summary(successes: int, episodes: int) -> dict:
    return {"successes": successes, "episodes": episodes,
            "success_rate": successes / episodes,
            "wilson95": list(wilson_interval(successes, episodes))}


def _row(**rates: int) -> dict:
    """One variant's cells, 200/200 unless given: gp_sign=150 sets "gp-sign (nominal)",
    gp_sign_r=150 "gp-sign (randomized)"."""
    return {column: _summary(rates.get(column.split(" ")[0].replace("-", "_")
                                       + ("_r" if "randomized" in column else ""), 200), 200)
            for column in column_names()}


def test_a_variant_discriminates_only_when_intervals_separate() -> None:
    cells = {
        "same": _row(),  # everything 200/200
        "nominal gp worse than randomized": _row(gp_regression=150),
        "close but overlapping": _row(gp_sign=196, gp_sign_r=200, analytic=199),
        "nominal gp worse than analytic": _row(gp_sign=120, gp_sign_r=125, analytic=190),
    }
    assert discriminating_variants(cells) == ["nominal gp worse than randomized",
                                              "nominal gp worse than analytic"]
    report = variants_report({"episodes": 200, "slow_episodes": 50, "probes": 1200, "seed": 0,
                              "cells": cells, "discriminating": discriminating_variants(cells)})
    assert "| nominal gp worse than randomized | 200/200 [0.98, 1.00] |" in report
    assert ": 2 (nominal gp worse than randomized, nominal gp worse than analytic)" in report


def test_variant_names_resolve_to_presets() -> None:
    assert variant_config("nominal") == variant_config("nominal", mode="dmp")  # the default
    assert variant_config("tight-0.2").geometry.radial_clearance_m == 0.0002
    assert variant_config("tilted", mode="hover").approach.mode == "hover"


def test_the_table_runs_on_the_sweep_engine_and_shares_its_trainings(tmp_path,
                                                                    monkeypatch) -> None:
    """The variants spec is a sweep: one training per training config (nominal and
    randomized shared by every row, the matched one of nominal and randomized being that
    row's own), one baseline cell per variant, and a table built from the cells' files."""
    import learners.studies.variants as variants
    from learners.studies.sweep import expand
    from learners.studies.variants import table_cells, variants_spec

    spec = variants_spec(variants=["nominal", "friction", "randomized"], episodes=3, probes=20)
    cells = expand(spec)
    trainings = {c.training.folder for c in cells if c.training is not None}
    assert len(trainings) == 3  # nominal, randomized, friction: no second nominal/randomized
    assert len({c.key for c in cells}) == 3 * 3 + 3 - 2  # 2 matched cells are their twin
    assert [c.policies for c in cells if c.training is None] == [
        ("lfd", "analytic", "spiral", "oracle")] * 3
    assert spec.eval_seed == 0 and spec.set == {"approach.mode": "hover"}

    def fake_outcome(cell, root):
        training = "none" if cell.training is None else cell.training.folder[:6]
        return {"summaries": [{"policy": p, "trained_on": training, **_summary(3, 3)}
                              for p in cell.policies], "held_out": None}

    monkeypatch.setattr(variants, "cell_outcome", fake_outcome)
    table, models, datasets = table_cells(spec, tmp_path)
    assert list(table) == ["nominal", "friction", "randomized"]
    assert set(table["friction"]) == set(column_names())
    nominal_hash = variant_config("nominal").config_hash()[:6]
    assert table["friction"]["gp-sign (nominal)"]["trained_on"] == nominal_hash
    assert table["friction"]["gp-sign (matched)"]["trained_on"] == variant_config(
        "friction").config_hash()[:6]
    assert table["nominal"]["gp-sign (matched)"] == table["nominal"]["gp-sign (nominal)"]
    assert models[("friction", "nominal")] == models[("nominal", "nominal")]
    assert datasets["friction"].name == "collect.npz" and len(set(datasets.values())) == 3


def test_variants_options_reach_the_spec() -> None:
    from learners.studies.sweep import SweepSpecError
    from learners.studies.variants import variants_spec

    spec = variants_spec(variants=["tilted"], episodes=7, probes=40, seed=3,
                         overrides={"gac.gamma": 0.4})
    assert (spec.presets, spec.episodes, spec.probes, spec.seeds, spec.eval_seed) == (
        ("tilted",), 7, (40,), (3,), 3)
    assert spec.set["gac.gamma"] == 0.4
    import pytest

    with pytest.raises(ValueError, match="unknown variants"):
        variants_spec(variants=["nothere"])
    with pytest.raises(SweepSpecError, match="gamma"):
        variants_spec(variants=["tilted"], overrides={"gac.gamma": 7.0})


def test_a_cad_training_takes_the_rows_geometry_and_not_its_errors() -> None:
    """`randomized@cad`: the randomized draws at the row's CAD geometry (clearance, chamfer),
    never the row's fixed errors (a calibrated grasp); shared where the geometry is nominal."""
    import yaml

    from learners.studies.sweep import SPEC_KEYS, expand, parse_spec
    from learners.studies.variants import SPEC_PATH

    data = yaml.safe_load(SPEC_PATH.read_text(encoding="utf-8"))
    assert set(data) <= set(SPEC_KEYS)
    data["grid"].update(preset=[None, "tight-0.2-chamfer", "grasp-offset"],
                        train=["randomized@cad"], probes=[20])
    trainings = {c.preset: c.training for c in expand(parse_spec(data)) if c.training}
    tight = trainings["tight-0.2-chamfer"].config
    assert tight["geometry"]["radial_clearance_m"] == 0.0002
    assert tight["geometry"]["chamfer_m"] == 0.0005
    assert tight["variation"] == trainings[None].config["variation"]  # randomized draws
    assert trainings["grasp-offset"].folder == trainings[None].folder  # its grasp is an error


def test_a_cad_training_runs_on_the_rows_robot() -> None:
    """A recipe at a row's CAD geometry also takes the row's embodiment: the contact filter
    fitted for `--config panda` is fitted on the arm's probes, and the wrist's recipe is
    unchanged (the arm's keys at their defaults)."""
    from learners.policies.contact_filter.policy import recipe_config
    from peg_env.config import build_config

    base = build_config("randomized")
    arm = recipe_config(build_config("panda", arm_base_xyz_m=(-0.45, 0.0, -0.1)))
    assert arm.wrist.embodiment == "panda"
    assert arm.wrist.arm_base_xyz_m == (-0.45, 0.0, -0.1)
    assert arm.variation == base.variation
    assert recipe_config(build_config()) == base


def test_pih_variants_finds_its_specs_from_any_directory(tmp_path, monkeypatch) -> None:
    """The defaults name configs/sweeps/...: from another directory they resolve to the
    repository's copies; a spec that exists nowhere is left as given, for the error."""
    from cli import _shipped_spec

    monkeypatch.chdir(tmp_path)
    for name in ("variants.yaml", "contact-filter.yaml"):
        assert _shipped_spec(Path("configs/sweeps") / name).is_file()
    assert _shipped_spec(Path("configs/sweeps/nothere.yaml")) == Path("configs/sweeps/nothere.yaml")
    (tmp_path / "mine.yaml").write_text("name: mine\n")
    assert _shipped_spec(Path("mine.yaml")) == Path("mine.yaml")  # the user's own, as given


def test_pih_variants_runs_end_to_end_with_the_filter_column(tmp_path) -> None:
    """The whole command at toy sizes: both sweeps on the engine, one row, every column
    (the contact filter's included), VARIANTS.md written; a rerun recomputes nothing."""
    from typer.testing import CliRunner

    from cli import app

    args = ["variants", "--variant", "nominal", "--probes", "40", "--episodes", "1",
            "--results", str(tmp_path / "results"), "--out", str(tmp_path / "work"),
            "--backend", "local", "--workers", "1"]
    first = CliRunner().invoke(app, args)
    assert first.exit_code == 0, first.output
    report = (tmp_path / "results" / "VARIANTS.md").read_text(encoding="utf-8")
    header = next(line for line in report.splitlines() if line.startswith("| variant |"))
    assert header.endswith("| gp-regression (matched) | contact-filter-calibrated |")
    row = next(line for line in report.splitlines() if line.startswith("| nominal |"))
    assert row.count("/1 [") == len(column_names()) + 1
    again = CliRunner().invoke(app, args)
    assert again.exit_code == 0 and "0 to run" in again.output, again.output
    # --filter-only: another filter's column replaces it; the other columns stay as recorded
    before = json.loads((tmp_path / "results" / "variants.json").read_text(encoding="utf-8"))
    other = CliRunner().invoke(app, [*args, "--filter-only", "--filter-spec",
                                     "configs/sweeps/contact-filter.yaml"])
    assert other.exit_code == 0, other.output
    after = json.loads((tmp_path / "results" / "variants.json").read_text(encoding="utf-8"))
    row_before, row_after = before["cells"]["nominal"], after["cells"]["nominal"]
    assert set(row_after) == set(column_names()) | {"contact-filter"}
    assert all(row_after[c] == row_before[c] for c in column_names())
    report = (tmp_path / "results" / "VARIANTS.md").read_text(encoding="utf-8")
    assert next(line for line in report.splitlines()
                if line.startswith("| variant |")).endswith("| gp-regression (matched) | "
                                                             "contact-filter |")


def test_pih_variants_filter_only_needs_a_table(tmp_path) -> None:
    """--filter-only without a variants.json to keep the other columns from: a clear error."""
    from typer.testing import CliRunner

    from cli import app

    result = CliRunner().invoke(app, ["variants", "--filter-only", "--results",
                                      str(tmp_path), "--backend", "local"])
    assert result.exit_code == 1
    assert "variants.json does not exist" in result.output
