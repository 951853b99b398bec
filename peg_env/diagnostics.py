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


EQUIVALENCE_SEED = 2026  # seed of the fixed offsets the contact models are compared on


def equivalence_offsets(n: int = 200, seed: int = EQUIVALENCE_SEED,
                        range_m: float = 0.010) -> NDArray[np.float64]:
    """Fixed offsets drawn from U[-range_m, range_m]^2 (m), shared by the equivalence test
    and `benchmarks/contact_equivalence.py`; the first k of them are the same for every n."""
    return np.random.default_rng(seed).uniform(-range_m, range_m, size=(n, 2))


def probe_sweep(env: PegInHoleEnv, offsets: NDArray[np.float64]) -> dict[str, NDArray[Any]]:
    """One probe per offset: quasi-static wrench (N, N·m), outcome, deepest penetration (m)."""
    n = len(offsets)
    out: dict[str, NDArray[Any]] = {"wrench": np.zeros((n, 6)), "inserted": np.zeros(n, bool),
                                     "converged": np.zeros(n, bool),
                                     "penetration_m": np.zeros(n), "contacts": np.zeros(n, int)}
    for i, offset in enumerate(offsets):
        result = run_probe(env, (float(offset[0]), float(offset[1])))
        out["wrench"][i] = result.wrench
        out["inserted"][i] = result.inserted
        out["converged"][i] = result.converged
        out["penetration_m"][i] = env.physics.max_penetration_m()
        out["contacts"][i] = env.physics.peg_contacts()
    return out


def wrench_agreement(candidate: dict[str, NDArray[Any]],
                     reference: dict[str, NDArray[Any]]) -> dict[str, float]:
    """How far a candidate sweep's wrenches are from the reference's on the same offsets:
    the worst relative Fz error, and the worst Mx and My errors as fractions of the
    reference sweep's range of that moment (the issue's bounds are 1 % and 5 %)."""
    w, w0 = candidate["wrench"], reference["wrench"]
    moment_range = np.ptp(w0[:, 3:5], axis=0)
    moment_err = np.abs(w[:, 3:5] - w0[:, 3:5]).max(axis=0) / moment_range
    return {"fz_rel_max": float(np.max(np.abs(w[:, 2] / w0[:, 2] - 1.0))),
            "mx_err_of_range": float(moment_err[0]), "my_err_of_range": float(moment_err[1]),
            "mx_range_nm": float(moment_range[0]), "my_range_nm": float(moment_range[1]),
            "outcomes_differ": int(np.sum(candidate["inserted"] != reference["inserted"]))}
