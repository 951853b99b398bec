"""`pih`: command-line shell over the library (argument parsing and printing only)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

app = typer.Typer(help="Force-guided peg-in-hole insertion after Jha et al. (2022): simulate "
                       "GAC probes, learn from demonstration, train GP policies, evaluate.",
                  no_args_is_help=True, add_completion=False)

ConfigOption = Annotated[Path | None, typer.Option(
    "--config", "-c", help="YAML config (default: the paper's parameters, configs/paper.yaml).",
    exists=True, dir_okay=False)]
SetOption = Annotated[list[str] | None, typer.Option(
    "--set", help="Override one config key, KEY=VALUE (YAML value), e.g. --set gamma=0.4. "
                  "Repeatable.")]


def _overrides(pairs: list[str] | None) -> dict[str, Any]:
    import yaml

    out: dict[str, Any] = {}
    for pair in pairs or []:
        if "=" not in pair:
            raise typer.BadParameter(f"--set expects KEY=VALUE, got {pair!r}")
        key, value = pair.split("=", 1)
        out[key.strip().replace(".", "__")] = yaml.safe_load(value)
    return out


def _config(config: Path | None, sets: list[str] | None) -> Any:
    from peg_env.config import ConfigError, build_config

    try:
        return build_config(config, **_overrides(sets))
    except ConfigError as exc:
        raise typer.BadParameter(str(exc)) from exc


@app.command("config")
def show_config(config: ConfigOption = None, set_: SetOption = None) -> None:
    """Print the resolved configuration as YAML, with the unit of every key."""
    from peg_env.config import to_commented_yaml

    resolved = _config(config, set_)
    typer.echo(to_commented_yaml(resolved), nl=False)
    typer.echo(f"# config hash: {resolved.config_hash()}")


@app.command()
def probe(
    dx: Annotated[float, typer.Option(help="Offset of the peg from the hole along x [m].")] = 0.004,
    dy: Annotated[float, typer.Option(help="Offset of the peg from the hole along y [m].")] = 0.0,
    plot: Annotated[Path | None, typer.Option(
        help="Write the GAC-vs-stiffness-follower wrench plot (PNG) here.")] = None,
    duration: Annotated[float, typer.Option(
        help="Simulated duration of each traced probe for the plot [s].")] = 2.0,
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """Run one GAC probe at offset (dx, dy) and print the quasi-static wrench.

    With --plot, also trace the GAC and the plain stiffness follower under the same reference
    for --duration seconds (the paper's GAC convergence figure, with its contrast).
    """
    from peg_env.diagnostics import controller_traces, run_probe
    from peg_env.env import WRENCH_LABELS, PegInHoleEnv

    resolved = _config(config, set_)
    env = PegInHoleEnv(resolved)
    result = run_probe(env, (dx, dy))
    units = ["N"] * 3 + ["N·m"] * 3
    for name, value, unit in zip(WRENCH_LABELS, result.wrench, units, strict=True):
        typer.echo(f"{name:>3} = {value:+.5f} {unit}")
    typer.echo(f"converged={result.converged} inserted={result.inserted} "
               f"duration={result.duration_s:.3f} s peak_force={result.peak_force_n:.3f} N")
    gac = resolved.gac
    expected = gac.approach_speed_m_per_s * (1 - gac.gamma) / gac.accommodation_gain_m_per_n_s
    typer.echo(f"GAC closed form v(1-γ)/K_a = {expected:.4f} N")
    if plot is not None:
        from learners.figures import plot_controller_traces

        traces = controller_traces(env, (dx, dy), duration)
        title = (f"Probe at offset ({dx * 1e3:.1f}, {dy * 1e3:.1f}) mm: reference descends at "
                 f"{gac.approach_speed_m_per_s * 1e3:.0f} mm/s, γ={gac.gamma}, "
                 f"K_a={gac.accommodation_gain_m_per_n_s:g} m/(N·s)")
        typer.echo(f"wrote {plot_controller_traces(traces, expected, title, plot)}")
    env.close()


@app.command()
def demo(
    out: Annotated[Path | None, typer.Option(
        help="Record the demonstration on the simulated wrist and write it here (.csv/.npz).")]
    = None,
    plot: Annotated[Path | None, typer.Option(
        help="Draw demonstration, DMP reproduction and three new goals (PNG).")] = None,
    demonstration: Annotated[Path | None, typer.Option(
        help="Demonstration to plot (default: the one shipped with pih, or --out).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the joystick command's jitter.")] = 0,
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """Regenerate the shipped demonstration (--out) and/or plot its DMP (--plot)."""
    from learners.demo_recording import record_demonstration
    from learners.demonstration import load_demonstration, save_demonstration
    from peg_env.approach import DMPApproach, demonstration_path

    resolved = _config(config, set_)
    if out is None and plot is None:
        raise typer.BadParameter("give --out PATH, --plot PATH or both")
    if out is not None:
        typer.echo(f"wrote {save_demonstration(record_demonstration(resolved, seed=seed), out)}")
    if plot is not None:
        from learners.figures import plot_dmp

        source = demonstration or out or demonstration_path(resolved.approach.demonstration)
        try:
            recorded = load_demonstration(source)
        except ValueError as exc:
            raise typer.BadParameter(str(exc)) from exc
        approach = DMPApproach(recorded)
        dt = float(np.median(np.diff(recorded.t)))
        reproduction = approach.dmp.rollout(dt=dt)
        goals = [recorded.goal + np.array(d) for d in
                 ((0.06, -0.04, 0.0), (-0.05, -0.09, 0.0), (0.03, 0.05, 0.01))]
        generalisations = [approach.dmp.rollout(recorded.start, g, dt=dt) for g in goals]
        written = plot_dmp(recorded.t, recorded.positions, reproduction, generalisations, plot)
        typer.echo(f"wrote {written}")


@app.command("collect")
def collect_command(
    out: Annotated[Path, typer.Option(help="Dataset file to write (.npz).")] = Path(
        "runs/probes.npz"),
    n: Annotated[int, typer.Option("--n", min=1, help="Number of probes (paper: 1,200).")]
    = 1200,
    seed: Annotated[int, typer.Option(help="Master seed of offsets and per-probe seeds.")] = 0,
    workers: Annotated[int | None, typer.Option(
        help="Worker processes (default: all cores). The data do not depend on it.")] = None,
    resume: Annotated[bool, typer.Option(
        help="Continue an interrupted collection of the same seed/size/config.")] = False,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing dataset file.")] = False,
    traces: Annotated[bool, typer.Option(
        help="Also store each probe's wrench time series (28 Hz, float32).")] = False,
    chunk_size: Annotated[int, typer.Option(
        min=1, help="Probes per atomically written chunk (what an interruption can lose).")]
    = 25,
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """Collect wrench/offset pairs: one GAC probe per offset drawn from U[-R, R]^2.

    Chunks are written atomically into OUT.parts/ as they finish; after a crash or Ctrl-C,
    rerun with --resume to finish without repeating or dropping a probe.
    """
    from tqdm import tqdm

    from learners.collect import DatasetError, collect, uniform_plan

    resolved = _config(config, set_)
    plan = uniform_plan(resolved, n, seed, traces=traces, chunk_size=chunk_size)
    bar = tqdm(total=n, unit="probe", desc="collect")

    def progress(done: int, total: int) -> None:
        bar.update(done - bar.n)

    start = time.perf_counter()
    try:
        path = collect(plan, out, workers=workers, resume=resume, overwrite=overwrite,
                       progress=progress)
    except (FileExistsError, DatasetError) as exc:
        bar.close()
        raise typer.BadParameter(str(exc)) from exc
    except KeyboardInterrupt:
        bar.close()
        typer.echo(f"interrupted; finished chunks are kept. Resume with: pih collect --out {out} "
                   f"--n {n} --seed {seed} --resume", err=True)
        raise typer.Exit(130) from None
    bar.close()
    typer.echo(f"wrote {path}: {n} probes in {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    app()
