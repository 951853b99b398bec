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
