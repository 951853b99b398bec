"""Probes per second on the Panda against the Cartesian wrist, and where the time goes.

`python -m benchmarks.arm [--probes 50] [--grid 5]` runs the same probes (reset at a random
offset, one step) on both embodiments, one after the other in one process, and prints a table:
probes/s, physics steps/s, and the wall time split into MuJoCo's stepping (`mj_step`, with
MuJoCo's own timers for its stages), the arm's inverse kinematics (`command`) and the rest of
the Python control loop (prober, sensor, env). `--grid N` also compares the converged wrench of
both on an N×N grid of offsets at the nominal hole (`wrench_grid`).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from peg_env.env import PegInHoleEnv

STAGES = {"collision": mujoco.mjtTimer.mjTIMER_POS_COLLISION,
          "constraint solver": mujoco.mjtTimer.mjTIMER_CONSTRAINT,
          "kinematics & inertia": mujoco.mjtTimer.mjTIMER_POS_KINEMATICS,
          "actuation & velocity": mujoco.mjtTimer.mjTIMER_ACTUATION}


def _timed(fn: Callable[..., Any], total: dict[str, float], name: str,
           after: Callable[[], None] | None = None) -> Callable[..., Any]:
    def wrapper(*args: Any) -> Any:
        start = time.perf_counter()
        try:
            return fn(*args)
        finally:
            total[name] += time.perf_counter() - start
            if after is not None:
                after()
    return wrapper


def probe_rate(embodiment: str, probes: int, seed: int = 0) -> dict[str, float]:
    """reset + one step at `probes` random offsets (U[-10, 10] mm), hover start."""
    env = PegInHoleEnv(mode="hover", embodiment=embodiment)
    physics = env.physics
    offsets = np.random.default_rng(seed).uniform(-0.01, 0.01, size=(probes, 2))
    total = {"tick": 0.0, "command": 0.0} | {k: 0.0 for k in STAGES}
    data = physics.data

    def read_timers() -> None:  # MuJoCo's stage timers of the last tick, then cleared
        for name, timer in STAGES.items():
            total[name] += data.timer[timer].duration
            data.timer[timer].duration = 0.0

    physics.tick = _timed(physics.tick, total, "tick", read_timers)  # type: ignore[method-assign]
    physics.command = _timed(physics.command, total, "command")  # type: ignore[method-assign]
    sim = 0.0
    start = time.perf_counter()
    for offset in offsets:
        env.reset(seed=seed, options={"offset": offset})
        _, _, _, _, info = env.step([0.0, 0.0])
        sim += info["sim_time"]
    wall = time.perf_counter() - start
    out = {"probes_per_s": probes / wall, "steps_per_s": sim / env.config.wrist.timestep_s / wall,
           "wall_s": wall, "python_s": wall - total["tick"] - total["command"]}
    out |= {f"{k}_s": v for k, v in total.items()}
    return out


def wrench_grid(n: int, half_m: float = 0.008, hole_xy: tuple[float, float] = (0.0, 0.0),
                friction: float | None = None) -> dict[str, Any]:
    """One probe per offset of an n×n grid over ±`half_m` on both embodiments: per cell the
    wrenches and outcomes, the differences relative to the wrist (Fz in %; the lateral
    force and the moment as |Δ| / |F| and |Δ| / |M| of the wrist's, in %) and the arm's
    converged tilt from its commanded (nominal) orientation, rad. `friction` (None: the
    config's) sets both bodies' peg/hole friction: at 0 the friction-locked lateral force
    vanishes and what remains is the tilt."""
    from peg_env.diagnostics import run_probe

    axis = np.linspace(-half_m, half_m, n)
    offsets = [(float(x), float(y)) for x in axis for y in axis]
    extra = {} if friction is None else {"friction": friction}
    envs = {e: PegInHoleEnv(mode="hover", embodiment=e, **extra) for e in ("cartesian", "panda")}
    arm = envs["panda"].physics
    cells = []
    for offset in offsets:
        res = {e: run_probe(env, offset, hole_xy=hole_xy) for e, env in envs.items()}
        tilt = float(np.linalg.norm(arm.flange_pose()[3:] - arm.nominal_pose[3:]))
        c, p = res["cartesian"].wrench, res["panda"].wrench
        cells.append({"offset_m": offset, "cartesian": c, "panda": p, "arm_tilt_rad": tilt,
                      "inserted": (res["cartesian"].inserted, res["panda"].inserted),
                      "fz_pct": 100 * (p[2] - c[2]) / c[2] if abs(c[2]) > 0.5 else float("nan"),
                      "lateral_pct": 100 * np.linalg.norm(p[:2] - c[:2]) / np.linalg.norm(c[:3]),
                      "moment_pct": (100 * np.linalg.norm(p[3:] - c[3:]) / np.linalg.norm(c[3:])
                                     if np.linalg.norm(c[3:]) > 1e-3 else float("nan"))})
    return {"cells": cells,
            "same_outcome": sum(cell["inserted"][0] == cell["inserted"][1] for cell in cells)}


def workspace_figure(path: str, n: int = 13) -> dict[str, Any]:
    """The figure of what changes over the protocol's 12 x 10 cm hole region (Cartesian
    stiffness per axis, apparent mass per axis, tilt per newton, joint-limit margin), saved to
    `path`; returns the ranges it shows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from peg_env.arm import workspace_map

    env = PegInHoleEnv(mode="hover", embodiment="panda")
    xs, ys = np.linspace(-0.06, 0.06, n), np.linspace(-0.05, 0.05, n)
    maps = workspace_map(env.physics, xs, ys)
    panels = [("K_x N/mm", maps["stiffness_n_per_m"][..., 0] / 1e3),
              ("K_y N/mm", maps["stiffness_n_per_m"][..., 1] / 1e3),
              ("K_z N/mm", maps["stiffness_n_per_m"][..., 2] / 1e3),
              ("tilt per force mrad/N", maps["tilt_per_force_rad_per_n"] * 1e3),
              ("apparent mass x kg", maps["apparent_mass_kg"][..., 0]),
              ("apparent mass y kg", maps["apparent_mass_kg"][..., 1]),
              ("apparent mass z kg", maps["apparent_mass_kg"][..., 2]),
              ("joint-limit margin rad", maps["joint_margin_rad"])]
    fig, axes = plt.subplots(2, 4, figsize=(15, 6.5), constrained_layout=True)
    extent = (1e3 * xs[0], 1e3 * xs[-1], 1e3 * ys[0], 1e3 * ys[-1])
    for ax, (title, values) in zip(axes.ravel(), panels, strict=True):
        image = ax.imshow(values, origin="lower", extent=extent, cmap="viridis")
        ax.plot(0, 0, "r+", ms=10)
        ax.set_title(title)
        ax.set_xlabel("hole x mm")
        ax.set_ylabel("hole y mm")
        fig.colorbar(image, ax=ax)
    fig.suptitle("Panda, joint impedance designed at the nominal hole (+): what moving the hole "
                 "over the 12 x 10 cm region changes (hover pose)")
    fig.savefig(path, dpi=90)
    return {title: (float(values.min()), float(values.max())) for title, values in panels}


def hole_positions(offset_m: tuple[float, float] = (0.004, 0.0)) -> list[dict[str, Any]]:
    """The converged wrench at one offset with the hole at the region's centre and two
    opposite corners, on both embodiments."""
    from peg_env.diagnostics import run_probe

    envs = {e: PegInHoleEnv(mode="hover", embodiment=e) for e in ("cartesian", "panda")}
    rows = []
    for hole in [(0.0, 0.0), (-0.06, -0.05), (0.06, 0.05)]:
        for name, env in envs.items():
            result = run_probe(env, offset_m, hole_xy=hole)
            rows.append({"hole_xy_m": hole, "embodiment": name, "wrench": result.wrench,
                         "peak_force_n": result.peak_force_n})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--probes", type=int, default=50)
    parser.add_argument("--grid", type=int, default=0, help="N: also compare wrenches, N×N")
    parser.add_argument("--figure", default="", help="PATH: also draw the workspace figure")
    parser.add_argument("--friction", type=float, default=None,
                        help="MU: the wrench grid at this peg/hole friction on both bodies "
                             "(default: the config's 0.3)")
    args = parser.parse_args()
    if args.figure:
        for title, (lo, hi) in workspace_figure(args.figure).items():
            print(f"{title}: {lo:.4g} .. {hi:.4g}")
        print("\n| hole x, y mm | embodiment | Fx | Fy | Fz N | Mx | My | Mz N·m | peak N |")
        print("|---|---|---|---|---|---|---|---|---|")
        for row in hole_positions():
            w = row["wrench"]
            x, y = (1e3 * v for v in row["hole_xy_m"])
            print(f"| {x:+.0f}, {y:+.0f} | {row['embodiment']} | "
                  + " | ".join(f"{v:+.3f}" for v in w[:3]) + " | "
                  + " | ".join(f"{v:+.4f}" for v in w[3:]) + f" | {row['peak_force_n']:.1f} |")
        print()
    if args.grid:
        grid = wrench_grid(args.grid, friction=args.friction)
        mu = "the config's" if args.friction is None else f"{args.friction:g}"
        print(f"converged wrench, panda vs cartesian, {args.grid}x{args.grid} offsets ±8 mm, "
              f"friction {mu}; same outcome in {grid['same_outcome']}/{len(grid['cells'])}\n")
        print("| offset mm | inserted c/p | Fz c | Fz p | Fz % | lateral % of F | moment % "
              "| arm tilt mrad |")
        print("|---|---|---|---|---|---|---|---|")
        for cell in grid["cells"]:
            x, y = (1e3 * v for v in cell["offset_m"])
            print(f"| {x:+.0f}, {y:+.0f} | {cell['inserted'][0]:d}/{cell['inserted'][1]:d} | "
                  f"{cell['cartesian'][2]:.3f} | {cell['panda'][2]:.3f} | {cell['fz_pct']:+.2f} | "
                  f"{cell['lateral_pct']:.1f} | {cell['moment_pct']:.0f} | "
                  f"{1e3 * cell['arm_tilt_rad']:.3f} |")
        print()
    rows = {e: probe_rate(e, args.probes) for e in ("cartesian", "panda")}
    print(f"{args.probes} probes each (reset + step, hover start, offsets U[-10, 10] mm)\n")
    print("| | cartesian | panda | panda / cartesian |")
    print("|---|---|---|---|")
    keys = ["probes_per_s", "steps_per_s", "wall_s", "tick_s", *[f"{k}_s" for k in STAGES],
            "command_s", "python_s"]
    for key in keys:
        c, p = rows["cartesian"][key], rows["panda"][key]
        ratio = p / c if c else float("nan")
        print(f"| {key} | {c:.3g} | {p:.3g} | {ratio:.2f} |")


if __name__ == "__main__":
    main()
