"""How much of the misalignment the wrench tells before the GAC has converged (issue: learn
from the transient; the paper's "future work").

A probe's physics and sensor noise up to any moment do not depend on when it will be stopped,
so one collection of converged probes with full-rate traces (`pih collect --traces
--trace-rate 280`) holds, for every contact time T, exactly the wrench a probe stopped by the
`contact_time` rule at T would report: the mean over the last `contact_window_s` of the
readings up to T after first contact (`prefix_wrench`, tested against a real contact-time probe).
`contact_time_study` then trains and tests the GP models on those prefix wrenches over random
splits, as the RMSE study does on the converged wrench.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from peg_env.config import build_config

from .collect import Dataset

CONTACT_TIMES_S = (0.01, 0.025, 0.05, 0.1, 0.2)  # s, the study's prefix lengths
CONVERGED = "converged"


def prefix_wrench(dataset: Dataset, contact_time_s: float, window_s: float | None
                  ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The wrench each probe would have reported had it stopped `contact_time_s` after first
    contact (mean over the last `window_s`; None: over the whole contact so far), and which
    probes reach that time in contact.

    Needs traces at the control rate. Indices follow the `contact_time` stop rule: the trace's
    k-th sample (0-based) is read k+1 ticks after the probe starts; first contact is the sample
    at `contact_start_s`; the probe stops round(T/dt) samples later.
    """
    config = build_config(dataset.meta["config"])
    dt = config.wrist.control_dt_s
    if dataset.traces is None or dataset.meta.get("trace_rate_hz") != config.wrist.control_rate_hz:
        raise ValueError("the transient study needs traces at the control rate: collect with "
                         f"--traces --trace-rate {config.wrist.control_rate_hz:g}")
    if dataset.contact_start_s is None:
        raise ValueError("the dataset has no contact_start_s (collected by an older pih)")
    wrench = dataset.traces["trace_wrench"].astype(float)
    length = dataset.traces["trace_length"]
    start = np.rint(dataset.contact_start_s / dt).astype(float) - 1  # NaN stays NaN
    ticks = max(1, round(contact_time_s / dt))
    window = ticks + 1 if window_s is None else max(1, min(ticks, round(window_s / dt)))
    out = np.zeros((len(dataset), 6))
    valid = np.isfinite(start) & ~dataset.inserted
    for i in np.flatnonzero(valid):
        end = int(start[i]) + ticks
        if end >= length[i]:
            valid[i] = False
            continue
        out[i] = wrench[i, end - window + 1:end + 1].mean(axis=0)
    return out, valid


def contact_time_study(series: dict[str, tuple[Dataset, float | None]],
                       contact_times_s: tuple[float, ...] = CONTACT_TIMES_S,
                       n_splits: int = 50, subset: int = 600, train_fraction: float = 0.75,
                       seed: int = 0, model_factory: Any = None,
                       progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Sign accuracy and RMSE (mean and std over `n_splits` random splits of a random
    `subset` of contact probes) per series and contact time, plus "converged". A series is a
    dataset and the window its prefix wrench is averaged over (s; None: the whole contact).

    The same probes and splits are used for every contact time of a dataset, so the curves
    differ only by what the wrench held at that time. The GP hyper-parameters are searched on
    each contact time's first split and held fixed for the others (a search per split would
    cost 50 times more, and the spread over splits is then the data's, not the optimiser's)."""
    from .gp import MisalignmentModel

    factory = model_factory or (lambda s: MisalignmentModel(random_state=s))
    labels = [*(f"{t * 1e3:g} ms" for t in contact_times_s), CONVERGED]
    results: dict[str, Any] = {"contact_times_s": list(contact_times_s), "n_splits": n_splits,
                               "subset": subset, "labels": labels, "datasets": {}}
    total = len(series) * len(labels) * n_splits
    done = 0
    for name, (dataset, window_s) in series.items():
        features = [prefix_wrench(dataset, t, window_s) for t in contact_times_s]
        features.append((dataset.wrench, dataset.contact_mask))
        usable = np.logical_and.reduce([valid for _, valid in features]) & dataset.contact_mask
        rows = np.flatnonzero(usable)
        rng = np.random.default_rng(seed)
        splits = []
        for _ in range(n_splits):
            chosen = rng.permutation(rows)[:min(subset, len(rows))]
            n_train = int(train_fraction * len(chosen))
            splits.append((chosen[:n_train], chosen[n_train:], int(rng.integers(2**31 - 1))))
        per_time = {}
        for label, (W, _) in zip(labels, features, strict=True):
            metrics = np.zeros((n_splits, 4))  # acc x, acc y, rmse x, rmse y
            thetas = None
            for k, (train, test, model_seed) in enumerate(splits):
                model = factory(model_seed).fit(W[train], dataset.offset[train], thetas=thetas)
                thetas = model.thetas_  # searched on the first split, then held fixed
                m = model.evaluate(W[test], dataset.offset[test])
                metrics[k] = (m["sign_acc_x"], m["sign_acc_y"], m["rmse_x"], m["rmse_y"])
                done += 1
                if progress:
                    progress(done, total)
            per_time[label] = {"accuracy_mean": metrics[:, :2].mean(axis=0).tolist(),
                               "accuracy_std": metrics[:, :2].std(axis=0).tolist(),
                               "rmse_mean_m": metrics[:, 2:].mean(axis=0).tolist(),
                               "rmse_std_m": metrics[:, 2:].std(axis=0).tolist()}
        results["datasets"][name] = {"n_usable": int(len(rows)), "window_s": window_s,
                                     "metrics": per_time}
    return results


def markdown_table(study: dict[str, Any]) -> str:
    """Accuracy and RMSE against contact time, one row per dataset and contact time."""
    lines = ["| data | contact time | sign accuracy x | sign accuracy y | RMSE x mm | RMSE y mm |",
             "|---|---|---|---|---|---|"]
    for name, entry in study["datasets"].items():
        for label in study["labels"]:
            m = entry["metrics"][label]
            acc, acc_sd = m["accuracy_mean"], m["accuracy_std"]
            rmse, rmse_sd = np.array(m["rmse_mean_m"]) * 1e3, np.array(m["rmse_std_m"]) * 1e3
            lines.append(f"| {name} | {label} | {acc[0]:.3f} ± {acc_sd[0]:.3f} | "
                         f"{acc[1]:.3f} ± {acc_sd[1]:.3f} | {rmse[0]:.2f} ± {rmse_sd[0]:.2f} | "
                         f"{rmse[1]:.2f} ± {rmse_sd[1]:.2f} |")
    return "\n".join(lines) + "\n"


def shortest_sufficient_contact_time(study: dict[str, Any], series: str,
                                     accuracy_loss: float = 0.01,
                                     rmse_ratio: float = 1.2) -> float | None:
    """The shortest studied contact time (s) whose mean sign accuracy is within
    `accuracy_loss` of the converged probe's on both axes and whose RMSE is within
    `rmse_ratio` times it; None if none is (the converged probe is then needed)."""
    metrics = study["datasets"][series]["metrics"]
    best = metrics[CONVERGED]
    for t, label in zip(study["contact_times_s"], study["labels"], strict=False):
        m = metrics[label]
        if all(a >= b - accuracy_loss for a, b in zip(m["accuracy_mean"], best["accuracy_mean"],
                                                       strict=True)) and \
                all(r <= rmse_ratio * b for r, b in zip(m["rmse_mean_m"], best["rmse_mean_m"],
                                                        strict=True)):
            return float(t)
    return None


def time_split_means(records: list[Any]) -> dict[str, float]:
    """Mean simulated time per phase (s) over the successful episodes, from
    `EpisodeRecord.time_split_s` (`peg_env.env.TIME_SPLIT` order)."""
    from peg_env.env import TIME_SPLIT

    wins = np.array([r.time_split_s for r in records if r.success], dtype=float)
    if wins.size == 0:
        return {phase: float("nan") for phase in TIME_SPLIT}
    return {phase: float(v) for phase, v in zip(TIME_SPLIT, wins.mean(axis=0), strict=True)}
