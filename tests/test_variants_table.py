"""`pih variants` bookkeeping on hand-made summaries (the physics of each variant is tested in
tests/test_variants.py; a real end-to-end table is too slow for a unit test)."""

from __future__ import annotations

from learners.evaluate import wilson_interval
from learners.variants import (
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


def test_matched_models_are_trained_on_each_variant_and_reused_where_they_exist(
        tmp_path, monkeypatch) -> None:
    """The "matched" column of a variant uses a model trained on that variant's probes; for
    nominal and randomized it is the row's own model, not a second training."""
    import learners.collect as collect
    import learners.evaluate as evaluate
    import learners.figures as figures
    import learners.train as train
    import learners.variants as variants
    from learners.variants import run_variant_table

    collected: list[str] = []
    evaluated: list[tuple[str, str, tuple[str, ...]]] = []

    def fake_collect(plan, out, *args):
        collected.append(out.stem)
        return out.stem

    def fake_evaluate(config, policies, protocol, counts, seed, *, model_path, stem, **kw):
        evaluated.append((stem, model_path.stem, tuple(policies)))
        return evaluate.Evaluation(
            summaries=[{"policy": p, **_summary(len(model_path.stem), 200)} for p in policies],
            records=[], json_path=tmp_path / "x.json", md_path=tmp_path / "x.md")

    monkeypatch.setattr(collect, "collect_once", fake_collect)
    monkeypatch.setattr(train, "train_model", lambda data, seed: (data, {}))
    monkeypatch.setattr(train, "save_trained",
                        lambda model, metrics, data, path: path)
    monkeypatch.setattr(evaluate, "evaluate_policies", fake_evaluate)
    monkeypatch.setattr(figures, "plot_variants", lambda *a: None)
    scored: list[tuple[str, str]] = []
    monkeypatch.setattr(variants, "model_accuracy", lambda model, data, seed: scored.append(
        (model.stem, data.stem)) or {"sign_accuracy": 1.0, "rmse_m": 0.0, "mean_std_m": 0.0})
    monkeypatch.setattr(variants, "support_statistics", lambda data, radius, lever: {
        "probes": 1.0, "support_radius_fraction": 0.5, "along_offset": 1.0,
        "along_tilt": float("nan")})
    table = run_variant_table(tmp_path, tmp_path / "work", variants=("nominal", "friction"),
                              stage=lambda name: None)
    assert collected == ["nominal", "randomized", "friction"]  # nominal's matched: no retrain
    assert [(stem, model) for stem, model, _ in evaluated] == [
        ("eval_nominal_nominal", "model_nominal"), ("eval_nominal_randomized", "model_randomized"),
        ("eval_friction_nominal", "model_nominal"),
        ("eval_friction_randomized", "model_randomized"),
        ("eval_friction_matched", "model_friction")]
    cells = table["cells"]
    assert cells["nominal"]["gp-sign (matched)"] == cells["nominal"]["gp-sign (nominal)"]
    assert cells["friction"]["gp-regression (matched)"]["successes"] == len("model_friction")
    assert set(cells["friction"]) == set(column_names())
    assert scored == [("model_nominal", "nominal"), ("model_randomized", "nominal"),
                      ("model_nominal", "nominal"), ("model_nominal", "friction"),
                      ("model_randomized", "friction"), ("model_friction", "friction")]
    report = (tmp_path / "VARIANTS.md").read_text()
    assert "## Why: how well each model reads" in report
    assert "| friction | 1 | 0.50 | 1.00 | – | 13/200 |" in report  # oracle: len("model_nominal")
