"""The contact height per wrist (`ContactFilterModel(wrist_height=True)`, issue 20).

What would make these fail:
- the fit: each wrist's offset and spread must be the median and 1.4826 MAD of its own
  probes' height residuals, and a fit without probes of one wrist must say so;
- the file: a model without the key reads one pooled offset and spread for both wrists (the
  filter then scores exactly as before), and one with it keeps it through save and load;
- the filter: a hypothesis' height term must use its own wrist's offset and spread, as the
  robust density's closed form says, and `predict` must put its height at that offset.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from learners.policies.contact_filter import ContactFilter, ContactFilterModel, Prior, Reading
from learners.policies.contact_filter.measurement import _height_by_wrist, robust_log_density
from peg_env.config import build_config

MODEL = Path(__file__).resolve().parents[1] / "results" / "contact_filter" / "model_nominal.json"
# stiff (offset, spread), soft (offset, spread): m; made up, far apart so a swap shows
WRISTS = [[8e-6, 1.5e-6], [1e-6, 8e-6]]


def _model(wrists: list[list[float]] | None) -> ContactFilterModel:
    values = ContactFilterModel.load(MODEL).to_dict()
    if wrists is not None:
        values["height_by_wrist_m_"] = wrists
    return ContactFilterModel.from_dict(values)


def test_each_wrist_gets_the_median_and_mad_of_its_own_probes() -> None:
    rng = np.random.default_rng(0)
    soft = np.arange(400) % 3 == 0
    rise = np.where(soft, rng.normal(-2e-6, 8e-6, 400), rng.normal(9e-6, 1.2e-6, 400))
    (stiff_off, stiff_std), (soft_off, soft_std) = _height_by_wrist(rise, soft)
    for offset, std, own in ((stiff_off, stiff_std, ~soft), (soft_off, soft_std, soft)):
        assert offset == np.median(rise[own])
        assert std == pytest.approx(1.4826 * np.median(np.abs(rise[own] - offset)), rel=1e-12)
    assert soft_std > 4 * stiff_std  # the draws' spreads, recovered
    with pytest.raises(ValueError, match="soft wrist"):
        _height_by_wrist(rise, np.zeros(400, dtype=bool))


def test_a_file_without_the_key_reads_the_pooled_height_and_one_with_it_keeps_it() -> None:
    pooled = _model(None)
    flags = np.array([0.0, 1.0])
    assert pooled.height_by_wrist_m_ is None
    assert pooled.height_offset_m(flags) == pooled.height_offset_m_
    assert pooled.height_std_m(flags) == pooled.widest_height_std_m == pooled.height_std_m_
    model = _model(WRISTS)
    np.testing.assert_array_equal(model.height_offset_m(flags), [8e-6, 1e-6])
    np.testing.assert_array_equal(model.height_std_m(flags), [1.5e-6, 8e-6])
    assert model.widest_height_std_m == 8e-6
    again = ContactFilterModel.from_dict(model.to_dict())
    assert again.height_by_wrist_m_ == WRISTS and again.wrist_height
    assert "height_by_wrist_m_" not in pooled.to_dict()


def test_the_filter_scores_each_hypothesis_height_by_its_own_wrist() -> None:
    config = build_config()
    model = _model(WRISTS)
    spread = 1.5
    filters = [ContactFilter(model, config, Prior.for_config(config), 2,
                             np.random.default_rng(0), use_pose=pose, spread=spread)
               for pose in (True, False)]
    # two hypotheses 6 mm from the hole, level parts, centred grasp: one stiff, one soft wrist
    x = np.zeros((2, 10))
    x[:, 0] = 0.006
    x[:, 8] = [0.0, 1.0]
    height, support, inserted = filters[0].predict(x, np.zeros(2))
    assert not inserted.any()
    # the same contact, lifted by each wrist's offset
    assert height[1] - height[0] == pytest.approx(WRISTS[1][0] - WRISTS[0][0], abs=1e-12)
    # a reading 5 µm below the soft hypothesis' height (12 µm below the stiff one's): the
    # height term is the robust density's
    z = float(height[1]) - 5e-6
    reading = Reading(np.zeros(2), z, support[1].copy(), False, 5.0)
    term = filters[0]._reading_loglik(x, reading) - filters[1]._reading_loglik(x, reading)
    for k, (_, std) in enumerate(WRISTS):
        error = np.array([abs(z - height[k])])
        expected = robust_log_density(error, spread * std, model.outlier_fraction_, 1, 1e-3)
        assert term[k] == pytest.approx(float(expected[0]), abs=1e-9)
    # 5 µm off is within the soft wrist's spread and far outside the stiff one's
    assert term[1] > term[0] + 5.0
