"""benchmarks.arm_gp_inputs: the out-of-range and fallback shares it reports mean what they say."""

from __future__ import annotations

import numpy as np

from benchmarks.arm_gp_inputs import MAX_STD_M, diagnose
from learners.models.gp import MisalignmentModel


def test_in_range_wrenches_are_read_and_far_ones_fall_back() -> None:
    rng = np.random.default_rng(0)
    D = rng.uniform(-0.01, 0.01, size=(60, 2))  # m
    W = np.column_stack([-400 * D[:, 0], -400 * D[:, 1], np.full(60, 5.0),  # N: a spring
                         -8 * D[:, 1], 8 * D[:, 0], np.zeros(60)])  # N·m
    W += rng.normal(0, 0.01, W.shape)
    model = MisalignmentModel(max_opt_points=60).fit(W, D)
    near = diagnose(model, W, D)
    assert near["outside_range"] == 0.0 and near["median_max_z"] < 3
    assert max(near["rmse_mm"]) < 1.0 and min(near["sign_acc"]) > 0.9
    assert near["fallback_any"] == 0.0
    far = W.copy()
    far[:, :2] += 200.0  # N: lateral forces far beyond any training wrench
    out = diagnose(model, far, D)
    assert out["outside_range"] == 1.0 and out["median_max_z"] > 20
    # the regressors revert to their prior: unsure everywhere, so gp-regression takes sign steps
    assert out["fallback_both"] == 1.0 and MAX_STD_M == 0.002
