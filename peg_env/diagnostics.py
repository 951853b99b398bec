"""Measurements of the simulation itself: controller traces, capture radius, penetration.

Shared by the tests, `pih probe` and the benchmarks, so each physics claim is measured by one
piece of code.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .env import PegInHoleEnv
from .probe import ProbeResult


def run_probe(env: PegInHoleEnv, offset: tuple[float, float], controller: str = "gac",
              duration_s: float | None = None, record: bool = False,
              hole_xy: tuple[float, float] = (0.0, 0.0)) -> ProbeResult:
    """Reset to an exact offset and run one probe with the chosen control law."""
    env.reset(options={"offset": offset, "hole_xy": hole_xy})
    return env.prober.probe(env.np_random, controller=controller, duration_s=duration_s,
                            record=record)


def controller_traces(env: PegInHoleEnv, offset: tuple[float, float],
                      duration_s: float) -> dict[str, dict[str, NDArray[np.float64]]]:
    """Wrench against time for the GAC and the plain stiffness follower, same reference."""
    traces = {}
    for controller in ("gac", "stiffness"):
        result = run_probe(env, offset, controller=controller, duration_s=duration_s,
                           record=True)
        assert result.trace is not None
        traces[controller] = result.trace
    return traces


def inserts(env: PegInHoleEnv, offset: tuple[float, float]) -> bool:
    return run_probe(env, offset).inserted


def capture_radius_m(env: PegInHoleEnv, direction_rad: float = 0.0, upper_m: float = 0.003,
                     tolerance_m: float = 5e-6) -> float:
    """Largest offset along a direction that still inserts in one probe (bisection)."""
    unit = np.array([np.cos(direction_rad), np.sin(direction_rad)])
    lo, hi = 0.0, upper_m
    if not inserts(env, (0.0, 0.0)):
        raise RuntimeError("an aligned peg does not insert: the scene is broken")
    if inserts(env, tuple(unit * hi)):
        raise RuntimeError(f"offset {hi} m still inserts; raise upper_m")
    while hi - lo > tolerance_m:
        mid = 0.5 * (lo + hi)
        if inserts(env, tuple(unit * mid)):
            lo = mid
        else:
            hi = mid
    return lo


def resting_penetration_m(env: PegInHoleEnv, offset: tuple[float, float]) -> dict[str, Any]:
    """Deepest peg/hole interpenetration at the end of a converged probe on the rim."""
    result = run_probe(env, offset)
    return {"penetration_m": env.physics.max_penetration_m(), "force_n": float(result.wrench[2]),
            "converged": result.converged, "contacts": env.physics.peg_contacts()}
