"""Matplotlib figures for `results/` (headless Agg backend; every function writes one PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
from typing import Any  # noqa: E402

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from peg_env.atomic_io import atomic_writer  # noqa: E402

GOAL_COLOURS = ("tab:blue", "tab:green", "tab:purple", "tab:brown")
WRENCH_LABELS = ("Fx [N]", "Fy [N]", "Fz [N]", "Mx [N·m]", "My [N·m]", "Mz [N·m]")


def _save(fig: plt.Figure, path: str | Path) -> Path:
    with atomic_writer(path) as fh:
        fig.savefig(fh, dpi=120, format="png")
    plt.close(fig)
    return Path(path)


def plot_controller_traces(traces: dict[str, dict[str, NDArray[np.float64]]],
                           expected_force_n: float, title: str, path: str | Path) -> Path:
    """The paper's GAC convergence figure beside the stiffness follower under one reference."""
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    styles = {"gac": ("GAC (paper Eq. 1)", "tab:blue"),
              "stiffness": ("stiffness follower", "tab:red")}
    for name, trace in traces.items():
        label, colour = styles.get(name, (name, None))
        for i, ax in enumerate(axes.flat):
            ax.plot(trace["time_s"], trace["wrench"][:, i], label=label, color=colour, lw=1.2)
    axes[0, 2].axhline(expected_force_n, color="k", ls="--", lw=0.8,
                       label="v(1-γ)/K_a")
    for i, ax in enumerate(axes.flat):
        ax.set_ylabel(WRENCH_LABELS[i])
        ax.grid(alpha=0.3)
        if i >= 3:
            ax.set_xlabel("time since probe start [s]")
    axes[0, 2].legend(loc="upper left", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_dmp(demo_t: NDArray[np.float64], demo_x: NDArray[np.float64],
             reproduction: tuple[NDArray[np.float64], NDArray[np.float64]],
             generalisations: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
             path: str | Path) -> Path:
    """Demonstration, its DMP reproduction and rollouts to new goals (side, top, height)."""
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.5))
    views = ((0, 2, "x [m]", "z [m]", "side view"), (0, 1, "x [m]", "y [m]", "top view"))
    for ax, (i, j, xl, yl, title) in zip(axes[:2], views, strict=True):
        ax.plot(demo_x[:, i], demo_x[:, j], "k-", lw=2.5, label="demonstration")
        ax.plot(reproduction[1][:, i], reproduction[1][:, j], "--", color="tab:orange", lw=1.5,
                label="DMP reproduction")
        for n, (_, x) in enumerate(generalisations):
            colour = GOAL_COLOURS[n % len(GOAL_COLOURS)]
            ax.plot(x[:, i], x[:, j], lw=1.2, color=colour, label=f"new goal {n + 1}")
            ax.plot(x[-1, i], x[-1, j], "o", color=colour)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.set_aspect("equal", adjustable="datalim")
    axes[0].legend(fontsize=8)
    axes[2].plot(demo_t, demo_x[:, 2], "k-", lw=2.5, label="demonstration")
    axes[2].plot(reproduction[0], reproduction[1][:, 2], "--", color="tab:orange")
    for n, (t, x) in enumerate(generalisations):
        axes[2].plot(t, x[:, 2], lw=1.2, color=GOAL_COLOURS[n % len(GOAL_COLOURS)])
    axes[2].set_xlabel("time [s]")
    axes[2].set_ylabel("z [m]")
    axes[2].set_title("height against time")
    axes[2].grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def plot_wrench_vs_misalignment(y_m: NDArray[np.float64], wrench: NDArray[np.float64],
                                inserted: NDArray[np.bool_], fixed_x_m: float,
                                path: str | Path) -> Path:
    """All six wrench components against the y offset at fixed x (paper Fig. 4)."""
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    contact = ~inserted
    for i, ax in enumerate(axes.flat):
        ax.plot(y_m[contact] * 1e3, wrench[contact, i], "o-", ms=3, lw=1)
        if inserted.any():
            ax.plot(y_m[inserted] * 1e3, np.zeros(inserted.sum()), "x", color="tab:green",
                    label="inserted (no contact wrench)")
        ax.set_ylabel(WRENCH_LABELS[i])
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="y", useOffset=False)
        if i >= 3:
            ax.set_xlabel("misalignment y [mm]")
    axes[0, 2].set_ylim(0.0, 1.25 * max(1e-9, float(np.max(wrench[contact, 2], initial=0.0))))
    if inserted.any():
        axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Quasi-static wrench against misalignment along y at x = {fixed_x_m * 1e3:.1f}"
                 " mm (GAC probe)")
    fig.tight_layout()
    return _save(fig, path)


def plot_rmse_vs_misalignment(result: dict, path: str | Path) -> Path:
    """Mean RMSE of the GP regressors against |misalignment| per axis (paper Fig. 5)."""
    edges = result["bin_edges_m"] * 1e3
    centres = 0.5 * (edges[:-1] + edges[1:])
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for axis, name in enumerate("xy"):
        mean, std = result["mean_rmse_m"][axis] * 1e3, result["std_rmse_m"][axis] * 1e3
        ax.errorbar(centres, mean, yerr=std, marker="o", capsize=3, label=f"{name} axis")
    ax.set_xlabel("|misalignment| along the axis [mm]")
    ax.set_ylabel("RMSE of predicted offset [mm]")
    ax.set_title(f"GP regression, mean ± std over {result['n_models']} random splits")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return _save(fig, path)


def plot_accuracy_vs_contact_time(study: dict, converged_time_s: dict[str, float],
                                  path: str | Path) -> Path:
    """Sign accuracy and regressor RMSE against the probe's time in contact, per dataset; the
    converged probe is drawn at its own mean contact time (`converged_time_s`)."""
    fig, (ax_acc, ax_rmse) = plt.subplots(1, 2, figsize=(12, 4.3))
    for name, entry in study["datasets"].items():
        times = [*study["contact_times_s"], converged_time_s[name]]
        metrics = [entry["metrics"][label] for label in study["labels"]]
        for axis, marker in ((0, "o"), (1, "s")):
            acc = np.array([m["accuracy_mean"][axis] for m in metrics])
            acc_sd = np.array([m["accuracy_std"][axis] for m in metrics])
            rmse = np.array([m["rmse_mean_m"][axis] for m in metrics]) * 1e3
            rmse_sd = np.array([m["rmse_std_m"][axis] for m in metrics]) * 1e3
            label = f"{name}, {'xy'[axis]}"
            ax_acc.errorbar(np.array(times) * 1e3, acc, yerr=acc_sd, marker=marker,
                            capsize=3, label=label)
            ax_rmse.errorbar(np.array(times) * 1e3, rmse, yerr=rmse_sd, marker=marker,
                             capsize=3, label=label)
    for ax, ylabel in ((ax_acc, "sign accuracy (held out)"), (ax_rmse, "RMSE [mm]")):
        ax.set_xscale("log")
        ax.set_xlabel("time in contact when the probe stops [ms] (last point: converged)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle(f"GP models on the wrench before convergence: mean ± std over "
                 f"{study['n_splits']} splits of {study['subset']} probes")
    fig.tight_layout()
    return _save(fig, path)


def plot_variants(cells: dict, columns: list[str], path: str | Path) -> Path:
    """Success rate per policy on every task variant, with Wilson 95 % intervals."""
    rates, bounds = success_matrix(cells, columns)
    variants = list(cells)
    fig, ax = plt.subplots(figsize=(13, 5.5))
    width = 0.8 / len(columns)
    x = np.arange(len(variants))
    for j, column in enumerate(columns):
        pos = x - 0.4 + (j + 0.5) * width
        err = np.abs(bounds[:, j, :].T - rates[:, j])
        # the default cycle has 10 colours: a further column (the contact filter's) in black
        ax.bar(pos, rates[:, j], width, label=column, color=f"C{j}" if j < 10 else "0.15")
        ax.errorbar(pos, rates[:, j], yerr=err, fmt="none", ecolor="k", elinewidth=0.8,
                    capsize=1.5)
    ax.set_xticks(x, variants, rotation=30, ha="right")
    ax.set_ylabel("success rate (Wilson 95 %)")
    ax.set_ylim(0, 1.05)
    ax.axhline(0.975, color="grey", ls=":", lw=0.8, label="97.5 %")
    ax.legend(fontsize=7, ncol=4, loc="lower center", bbox_to_anchor=(0.5, 1.0))
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return _save(fig, path)


def plot_sweep(pooled: list[dict], path: str | Path, title: str = "") -> Path:
    """A sweep against training-set size (`pih sweep`): success rate with Wilson 95 %
    intervals and probes per insertion (error bars: the range of the per-seed means), seeds
    pooled, one line per policy (and config, when the grid has several)."""
    several = len({config_label(r["preset"], r["set"]) for r in pooled}) > 1
    lines: dict[str, list[dict]] = {}
    for r in pooled:
        name = r["policy"] + (f" ({config_label(r['preset'], r['set'])})" if several else "")
        lines.setdefault(name, []).append(r)
    sizes = sorted({r["train_probes"] for r in pooled})
    fig, (rate_ax, probe_ax) = plt.subplots(1, 2, figsize=(11, 4.2))
    for j, (name, rows) in enumerate(lines.items()):
        rows = sorted(rows, key=lambda r: r["train_probes"])
        dodge = 1 + 0.025 * (j - (len(lines) - 1) / 2)  # keep overlapping intervals apart
        x = np.array([r["train_probes"] for r in rows], float) * dodge
        rate = np.array([r["success_rate"] for r in rows])
        rate_err = np.clip([rate - [r["wilson_low"] for r in rows],  # clip: rounding at 0, 1
                            np.array([r["wilson_high"] for r in rows]) - rate], 0, None)
        rate_ax.errorbar(x, rate, yerr=rate_err, marker="o", capsize=3, label=name)
        probes = np.array([np.nan if r["mean_probes_success"] is None
                           else r["mean_probes_success"] for r in rows])
        spread = np.array([r["mean_probes_success_range"] or (np.nan, np.nan) for r in rows],
                          float)
        probe_err = np.abs(np.array([probes - spread[:, 0], spread[:, 1] - probes]))
        probe_ax.errorbar(x, probes, yerr=probe_err, marker="o", capsize=3, label=name)
    for ax in (rate_ax, probe_ax):
        ax.set_xscale("log")
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.set_xlabel("training probes")
        ax.grid(alpha=0.3)
    rate_ax.set_ylabel("success rate (seeds pooled, Wilson 95 %)")
    rate_ax.set_ylim(0, 1.05)
    probe_ax.set_ylabel("probes per insertion (range over seeds)")
    probe_ax.set_ylim(bottom=0)
    rate_ax.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def success_matrix(cells: dict[str, dict[str, dict[str, Any]]], columns: list[str]
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Success rates and their Wilson intervals (variants × columns, and × 2)."""
    missing = {"success_rate": np.nan, "wilson95": (np.nan, np.nan)}  # a row a spec leaves out
    rates = np.array([[row.get(c, missing)["success_rate"] for c in columns]
                      for row in cells.values()])
    bounds = np.array([[row.get(c, missing)["wilson95"] for c in columns]
                       for row in cells.values()])
    return rates, bounds


def config_label(preset: str | None, grid_set: dict[str, Any]) -> str:
    """A sweep config's name in tables and legends: its preset, then its grid keys."""
    parts = [preset or "base"] + [f"{k}={v}" for k, v in grid_set.items()]
    return ", ".join(parts)
