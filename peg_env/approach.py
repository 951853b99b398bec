"""The approach phase of reset: the DMP learned from one demonstration (the paper's LfD part).

`DMPApproach` fits one DMP per Cartesian component to the demonstration once, then gives the
commanded flange path from a (possibly randomised) start to the hover pose above the estimated
hole. The env follows it on the physical wrist, so the probe starts where a real robot's DMP
would have put the peg.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from peg_env.demonstration import Demonstration, load_demonstration
from peg_env.dmp import DMP

SHIPPED_DEMONSTRATION = Path(__file__).resolve().parent / "data" / "demonstration.csv"


def demonstration_path(configured: str) -> Path:
    """The configured demonstration file, or the one shipped with pih."""
    return Path(configured) if configured else SHIPPED_DEMONSTRATION


class DMPApproach:
    """Approach trajectories generalised from one demonstration."""

    def __init__(self, demonstration: Demonstration, n_basis: int = 50) -> None:
        self.demonstration = demonstration
        self.dmp = DMP(n_basis=n_basis).fit(demonstration.t, demonstration.positions)

    @classmethod
    def from_file(cls, path: str | Path) -> DMPApproach:
        return cls(load_demonstration(path))

    def trajectory(self, start: NDArray[np.float64], goal: NDArray[np.float64],
                   dt_s: float, duration_s: float = 0.0) -> NDArray[np.float64]:
        """Commanded positions (T, 3), one per control tick, from start to goal."""
        duration = duration_s if duration_s > 0 else None
        _, positions = self.dmp.rollout(start, goal, duration=duration, dt=dt_s)
        return positions
