"""Matplotlib figures for `results/` (headless Agg backend; every function writes one PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

WRENCH_LABELS = ("Fx [N]", "Fy [N]", "Fz [N]", "Mx [N·m]", "My [N·m]", "Mz [N·m]")


def _save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)
    return path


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
