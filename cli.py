"""`pih`: command-line shell over the library (argument parsing and printing only)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from shlex import join as shell_join
from shlex import quote
from typing import Annotated, Any

import typer

app = typer.Typer(help="Force-guided peg-in-hole insertion after Jha et al. (2022): simulate "
                       "GAC probes, learn from demonstration, train GP policies, evaluate.",
                  no_args_is_help=True, add_completion=False,
                  # plain click output: an error is one "Error: ..." line, never a boxed or
                  # wrapped message, and never a traceback
                  rich_markup_mode=None, pretty_exceptions_enable=False)

ConfigOption = Annotated[str | None, typer.Option(
    "--config", "-c", help="YAML config file, or the name of a packaged preset (tilted, "
                           "grasp-offset, soft-wrist, tight-0.2, real-sensor, randomized, ...: "
                           "peg_env/presets/), overriding the built-in defaults, which are the "
                           "paper's parameters (`pih config` prints them; configs/paper.yaml is a "
                           "commented dump of them).")]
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


def _shipped_spec(path: Path) -> Path:
    """A relative spec path as given if it exists here, else the repository's own copy (the
    `pih variants` defaults name `configs/sweeps/...`, which must work from any directory)."""
    if path.is_absolute() or path.is_file():
        return path
    shipped = Path(__file__).resolve().parent / path
    return shipped if shipped.is_file() else path


def _config(config: Path | None, sets: list[str] | None) -> Any:
    from peg_env.config import ConfigError, build_config

    try:
        resolved = build_config(config, **_overrides(sets))
    except ConfigError as exc:
        raise typer.BadParameter(str(exc)) from exc
    if resolved.wrist.embodiment == "panda":  # before any worker meets the missing extra
        from peg_env.panda import ArmExtraMissing, asset_dir

        try:
            asset_dir()
        except ArmExtraMissing as exc:
            raise typer.BadParameter(str(exc)) from exc
    return resolved


@contextmanager
def _command_errors(usage_errors: tuple[type[BaseException], ...],
                    interrupted: str | Callable[[], str], progress: Any = None) -> Iterator[None]:
    """How every long command ends on trouble: one of its `usage_errors` is a one-line usage
    error (exit 2), Ctrl-C closes the progress bars and prints what was kept and how to go on
    (`interrupted`, or a callable computing it then; exit 130), and the bars are closed in
    every case."""
    try:
        yield
    except usage_errors as exc:
        raise typer.BadParameter(str(exc)) from exc  # click prints it after `finally`
    except KeyboardInterrupt:
        if progress is not None:
            progress.close()  # before the message, so no bar redraws over it
        typer.echo(interrupted if isinstance(interrupted, str) else interrupted(), err=True)
        raise typer.Exit(130) from None
    finally:
        if progress is not None:
            progress.close()


class _ProgressBars:
    """One tqdm bar per named piece of work, as a `progress(name, done, total)` callback;
    `close()` closes them all (a bar closes itself when its work is done)."""

    def __init__(self, describe: Any = None, **bar_options: Any) -> None:
        self.describe = describe or (lambda name: name[:40])
        self.options = bar_options
        self.bars: dict[str, Any] = {}

    def __call__(self, name: str, done: int, total: int) -> None:
        from tqdm import tqdm

        if name not in self.bars:
            self.bars[name] = tqdm(total=total, desc=self.describe(name), **self.options)
        bar = self.bars[name]
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()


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
    from peg_env.diagnostics import run_probe
    from peg_env.env import WRENCH_LABELS, PegInHoleEnv
    from peg_env.probe import gac_steady_force_n

    resolved = _config(config, set_)
    env = PegInHoleEnv(resolved)
    try:
        result = run_probe(env, (dx, dy))
    except ValueError as exc:
        raise typer.BadParameter(f"--dx/--dy: {exc}") from None
    units = ["N"] * 3 + ["N·m"] * 3
    for name, value, unit in zip(WRENCH_LABELS, result.wrench, units, strict=True):
        typer.echo(f"{name:>3} = {value:+.5f} {unit}")
    typer.echo(f"converged={result.converged} inserted={result.inserted} "
               f"duration={result.duration_s:.3f} s peak_force={result.peak_force_n:.3f} N")
    if result.off_surface:
        typer.echo("the peg went past the edge of the plate (it was never above the surface)")
    typer.echo(f"GAC closed form v(1-γ)/K_a = {gac_steady_force_n(resolved):.4f} N")
    if plot is not None:
        from learners.studies.analysis import gac_figure

        typer.echo(f"wrote {gac_figure(env, (dx, dy), duration, plot)}")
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
    from learners.data.demo_recording import record_demonstration
    from peg_env.approach import demonstration_path
    from peg_env.demonstration import load_demonstration, save_demonstration

    resolved = _config(config, set_)
    if out is None and plot is None:
        raise typer.BadParameter("give --out PATH, --plot PATH or both")
    if out is not None:
        typer.echo(f"wrote {save_demonstration(record_demonstration(resolved, seed=seed), out)}")
    if plot is not None:
        from learners.studies.analysis import dmp_figure

        source = demonstration or out or demonstration_path(resolved.approach.demonstration)
        try:
            recorded = load_demonstration(source)
        except ValueError as exc:
            raise typer.BadParameter(str(exc)) from exc
        typer.echo(f"wrote {dmp_figure(recorded, plot)}")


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
        help="Also store each probe's wrench time series (float32, at --trace-rate).")] = False,
    trace_rate: Annotated[float, typer.Option(
        help="Sample rate of stored traces [Hz]: 28, or 280 for every control tick (what the "
             "transient study needs).")] = 28.0,
    chunk_size: Annotated[int, typer.Option(
        min=1, help="Probes per atomically written chunk (what an interruption can lose).")]
    = 25,
    backend: Annotated[str, typer.Option(
        help="local (worker processes) or ray (one Ray task per chunk; needs pih[ray]). "
             "The data do not depend on it.")] = "local",
    address: Annotated[str | None, typer.Option(
        help="With --backend ray: an existing Ray cluster, auto or host:port (default: a "
             "private local Ray with --workers CPUs).")] = None,
    hole_region: Annotated[tuple[float, float] | None, typer.Option(
        help="X Y [m]: also move the hole per probe, uniformly over an X by Y rectangle "
             "centred on its nominal position (the moving-hole protocol's region is 0.12 0.10); "
             "default: every probe at the nominal hole, as in the paper.")] = None,
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """Collect wrench/offset pairs: one GAC probe per offset drawn from U[-R, R]^2.

    Chunks are written atomically into OUT.parts/ as they finish; after a crash or Ctrl-C,
    rerun with --resume to finish without repeating or dropping a probe.
    """
    from contextlib import nullcontext

    from tqdm import tqdm

    from learners.data.collect import DatasetError, collect, uniform_plan

    resolved = _config(config, set_)
    try:
        plan = uniform_plan(resolved, n, seed, traces=traces, chunk_size=chunk_size,
                            trace_rate_hz=trace_rate, hole_region_m=hole_region)
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from None
    session, runner, backend_error = _collect_backend(backend, address, workers)
    bar = tqdm(total=n, unit="probe", desc="collect")

    def progress(done: int, total: int) -> None:
        bar.update(done - bar.n)

    start = time.perf_counter()
    hint = ("interrupted; finished chunks are kept. Resume with: "
            + _resume_command(out, n, seed, traces, chunk_size, config, set_, trace_rate,
                              hole_region))
    with _command_errors((FileExistsError, DatasetError, *backend_error), hint, bar), \
            session if session is not None else nullcontext():
        path = collect(plan, out, workers=workers, resume=resume, overwrite=overwrite,
                       progress=progress, runner=runner)
    typer.echo(f"wrote {path}: {n} probes in {time.perf_counter() - start:.1f} s")


def _collect_backend(backend: str, address: str | None, workers: int | None
                     ) -> tuple[Any, Any, tuple[type[Exception], ...]]:
    """(Ray session or None, chunk runner or None, the backend's start-up error types)."""
    if backend not in ("local", "ray"):
        raise typer.BadParameter(f"--backend must be local or ray, got {backend!r}")
    if backend == "local":
        if address is not None:
            raise typer.BadParameter("--address needs --backend ray")
        return None, None, ()
    try:
        from learners.runtime import ray_backend
    except ImportError:
        raise typer.BadParameter('--backend ray needs Ray: pip install -e ".[ray]"') from None
    from learners.data.collect import run_chunks_on_ray

    return (ray_backend.session(workers, address), run_chunks_on_ray,
            (ray_backend.BackendError,))


def _resume_command(out: Path, n: int, seed: int, traces: bool, chunk_size: int,
                    config: Path | str | None, sets: list[str] | None,
                    trace_rate: float = 28.0,
                    hole_region: tuple[float, float] | None = None) -> str:
    """The exact `pih collect` command that finishes an interrupted collection: every option
    that shapes the plan (size, seed, traces, chunk size, config, overrides) is repeated."""
    words = ["pih", "collect", "--out", str(out), "--n", str(n), "--seed", str(seed),
             "--chunk-size", str(chunk_size)]
    if traces:
        words += ["--traces", "--trace-rate", f"{trace_rate:g}"]
    if hole_region is not None:
        words += ["--hole-region", *(f"{v!r}" for v in hole_region)]
    if config is not None:
        words += ["--config", str(config)]
    for pair in sets or []:
        words += ["--set", pair]
    return shell_join([*words, "--resume"])


@app.command()
def train(
    data: Annotated[Path, typer.Option(help="Dataset from `pih collect`.", exists=True,
                                       dir_okay=False)] = Path("runs/probes.npz"),
    out: Annotated[Path, typer.Option(help="Model file to write (.npz, no pickle).")] = Path(
        "runs/model.npz"),
    test_fraction: Annotated[float, typer.Option(
        help="Share of contact probes held out for the reported metrics.")] = 0.25,
    seed: Annotated[int, typer.Option(help="Seed of the split and the optimiser.")] = 0,
    input_floor: Annotated[bool, typer.Option(
        help="Scale each wrench input by its training std but never below the FT 300's step "
             "(0.01 N, 0.001 N·m), leaving out components that vary less (the default, issue "
             "21); --no-input-floor: the training std alone, all six components, as models "
             "before it (they read a real sensor at chance: results/SENSOR_ROBUSTNESS.md).")]
    = True,
) -> None:
    """Fit per-axis GP regressors (offset) and classifiers (sign) on the contact wrench.

    Prints the held-out RMSE (mm) and sign accuracy per axis and stores them with the model.
    """
    from learners.data.collect import DatasetError, load_dataset
    from learners.models.train import save_trained, train_model

    try:
        dataset = load_dataset(data)
    except DatasetError as exc:
        raise typer.BadParameter(str(exc)) from exc
    typer.echo(f"training on {data} ({len(dataset)} probes, {int(dataset.contact_mask.sum())} "
               "in contact) ...")
    scaling = {} if input_floor else {"input_floor": None}
    model, metrics = train_model(dataset, test_fraction=test_fraction, seed=seed, **scaling)
    path = save_trained(model, metrics, dataset, out)
    for axis in ("x", "y"):
        typer.echo(f"{axis}: RMSE {metrics[f'rmse_{axis}'] * 1e3:.3f} mm, sign accuracy "
                   f"{metrics[f'sign_acc_{axis}']:.3f} (held-out n={metrics['n_test']})")
    typer.echo(f"fit {metrics['fit_time_s']:.1f} s; wrote {path}")


@app.command("fit-filter")
def fit_filter_command(
    out: Annotated[Path, typer.Option(help="Model file to write (.json).")] = Path(
        "runs/contact_filter.json"),
    probes: Annotated[int, typer.Option(min=20, help="Training probes.")] = 1200,
    seed: Annotated[int, typer.Option(help="Seed of the probes.")] = 0,
    grasp_spread: Annotated[bool, typer.Option(
        help="Let a flat contact's support spread grow with the hypothesis' grasp offset, per "
             "wrist, where the probes support it (BIC). Off by default until the table is run "
             "with it; on a 100-episode development set under fit 2 it lifted soft-wrist and "
             "cost the randomized row (results/CONTACT_FILTER.md).")] = False,
    grasp_gain: Annotated[bool, typer.Option(
        help="Fit how far a flat contact's support follows the tip's shift off the sensor "
             "axis, along and across the offset, per wrist (the wrist turns under the moment "
             "and the load moves toward its axis). Off by default: on a 100-episode "
             "development set it fits the truth better but did not insert more "
             "(results/CONTACT_FILTER.md, 'grasp-shift's misfit').")] = False,
    compliant: Annotated[bool, typer.Option(
        help="Model a soft wrist's turn under the contact's moment (the face rests where "
             "the spring's moment balances the contact's) and let the filter infer the "
             "wrist's compliance 1/k. Off by default until the table is run with it "
             "(results/CONTACT_FILTER.md, 'the compliant contact').")] = False,
    wrist_height: Annotated[bool, typer.Option(
        help="Fit the contact height's offset and spread per wrist (a soft wrist's contact "
             "sits lower and scatters more) instead of pooled; the filter reads each "
             "hypothesis' own. Off by default: a better fit of the truth that inserted no "
             "more (results/CONTACT_FILTER.md, 'the contact height per wrist').")] = False,
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """Fit the contact-filter policy's measurement model (learners/policies/contact_filter/).

    Collects PROBES probes under the randomized preset's variation at the geometry of the
    given config (radii, clearance, chamfer) and on its robot (the wrist, or the arm of
    --config panda), with privileged labels, and fits the model's constants. Use it with:
    pih evaluate --policy contact-filter --model OUT --config ...
    """
    from learners.policies.contact_filter import fit_filter

    resolved = _config(config, set_)
    typer.echo(f"collecting {probes} probes under the randomized variation ...")
    model, _ = fit_filter(resolved, probes, seed, grasp_spread=grasp_spread,
                          grasp_gain=grasp_gain, compliant=compliant,
                          wrist_height=wrist_height)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    fitted = {k: v for k, v in model.to_dict().items() if not k.startswith(("lever", "geom"))}
    typer.echo(f"fitted {fitted}; wrote {out}")


@app.command("evaluate")
def evaluate_command(
    policy: Annotated[list[str], typer.Option(
        help="Policy: lfd, analytic, gp-sign (the paper's LfD+SL), gp-regression (ours), "
             "gp-transient, spiral, rl (pih train-rl), contact-filter (pih fit-filter; its "
             "ablation: contact-filter-one-wrench, contact-filter-pose, "
             "contact-filter-history, its variants with a divergence guard: "
             "contact-filter-guarded, contact-filter-cautious, which also pulls a move "
             "back until safe, and contact-filter-ramped, whose guard loosens as the probes "
             "run out; contact-filter-rocking adds rocking probes, the wrist turned 2 degrees "
             "about the tip, episode.tilt_action; contact-filter-rescan and "
             "contact-filter-rocking-rescan are the ramped and the rocking policy whose filter "
             "searches the whole history again after each probe; contact-filter-chord is "
             "the rocking-rescan policy reading a crossing contact's support anywhere on "
             "the chord across the hole's edge; contact-filter-calibrated is the chord "
             "policy with its readings' spreads widened by half and, where the robot does "
             "not re-grasp between episodes, the grasp calibrated across them; "
             "contact-filter-wide the calibrated policy with them doubled, measured, not "
             "better; the calibrated policy's ablation: contact-filter-calibrated-one-wrench, "
             "contact-filter-calibrated-pose, contact-filter-calibrated-history, its inputs "
             "switched off as in the default's), "
             "oracle (knows where the peg tip is: a ceiling, not a method). Repeatable.")],
    protocol: Annotated[str, typer.Option(
        help="known-location (error U[-R,R]^2 at the nominal hole) or moving-hole (hole in a "
             "12x10 cm region, biased camera estimate).")] = "known-location",
    episodes: Annotated[int | None, typer.Option(
        min=1, help="Episodes (default: the protocol's, 80 or 50 as in the paper).")] = None,
    model: Annotated[Path | None, typer.Option(
        help="Model from `pih train` (needed by the GP policies), for rl a `pih train-rl` "
             "run folder or its policy.npz, for contact-filter a `pih fit-filter` .json.")]
    = None,
    seed: Annotated[int, typer.Option(help="Seed of the episode list (same for all policies).")]
    = 0,
    force: Annotated[bool, typer.Option(
        help="Use a model trained for another configuration (its config hash differs) or "
             "under another sensor (its sensor section differs).")]
    = False,
    results: Annotated[Path, typer.Option(help="Folder for the JSON and Markdown tables.")]
    = Path("results"),
    protocols: Annotated[Path | None, typer.Option(
        help="Protocol error models (YAML); default configs/protocols.yaml values.",
        exists=True, dir_okay=False)] = None,
    workers: Annotated[int | None, typer.Option(
        min=1, help="Worker processes (default: all cores). The episodes do not depend on it.")]
    = None,
    minari: Annotated[str | None, typer.Option(
        help="Also record every transition into this local Minari dataset, e.g. "
             "pih/gp-regression-v0 (needs pih[minari]; one step-based policy; root "
             "$MINARI_DATASETS_PATH or ~/.minari/datasets).")] = None,
    video: Annotated[Path | None, typer.Option(
        help="Also write an MP4 of each policy's first episodes into this folder (frames at "
             "the env's render_fps of simulated time; needs pih[video] and off-screen GL, "
             "e.g. MUJOCO_GL=egl).", file_okay=False)] = None,
    video_episodes: Annotated[int, typer.Option(
        min=1, help="Episodes per policy with --video.")] = 1,
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """Run policies on a protocol; print a table and write JSON + Markdown into RESULTS."""
    import yaml

    from learners.evaluation.evaluate import (
        EvaluationError,
        ProtocolConfig,
        evaluate_policies,
        markdown_table,
    )

    resolved = _config(config, set_)
    try:
        protocol_config = ProtocolConfig.from_yaml(protocols) if protocols else ProtocolConfig()
        n = episodes or protocol_config.default_episodes(protocol)
    except (OSError, ValueError, TypeError, yaml.YAMLError) as exc:
        raise typer.BadParameter(" ".join(str(exc).split())) from exc
    progress = _ProgressBars(lambda name: f"{protocol}/{name}", unit="episode")
    # every option that shapes the numbers, so that the header reproduces them
    command = " ".join(["pih evaluate", *(f"--policy {p}" for p in policy),
                        f"--protocol {protocol}", f"--episodes {n}", f"--seed {seed}",
                        *([f"--config {config}"] if config else []),
                        *(f"--set {quote(pair)}" for pair in set_ or []),
                        *([f"--model {model}"] if model else []),
                        *([f"--protocols {protocols}"] if protocols else []),
                        *(["--force"] if force else [])])

    with _command_errors((EvaluationError,), "interrupted; nothing was written", progress):
        got = evaluate_policies(
            resolved, policy, protocol, n, seed, protocols=protocol_config, model_path=model,
            force=force, workers=workers, results=results,
            stem=f"eval_{protocol}_{'+'.join(policy)}", minari_dataset=minari,
            header=f"Command: {command}\n\nConfig hash: `{resolved.config_hash()}`\n\n",
            progress=progress, video=video, video_episodes=video_episodes)
    typer.echo(markdown_table(got.summaries))
    typer.echo(f"wrote {got.json_path} and {got.md_path.name}")
    if video is not None:
        typer.echo(f"wrote {len(policy) * min(video_episodes, n)} videos to {video}")
    if got.minari_path is not None:
        typer.echo(f"wrote Minari dataset {minari} ({len(got.records)} episodes) to "
                   f"{got.minari_path}")


@app.command("render-strip")
def render_strip(
    out: Annotated[Path, typer.Option(help="PNG to write.", dir_okay=False)]
    = Path("results/fig_episode_strip.png"),
    seed: Annotated[int, typer.Option(help="Reset seed of both episodes.")] = 0,
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """Draw a frame strip of two episodes: an insertion and the closed form failing on a 3°
    tilted hole, a frame after the approach and after every probe (off-screen GL, e.g.
    MUJOCO_GL=egl)."""
    from learners.evaluation.evaluate import episode_strip

    rows = episode_strip(_config(config, set_), out, seed=seed)
    for row in rows:
        typer.echo(f"{row['label']}: {row['policy']} {row['outcome']}")
    typer.echo(f"wrote {out}")


@app.command()
def reproduce(
    quick: Annotated[bool, typer.Option(
        help="Small sizes (under 5 minutes), written to results/quick/ unless --results.")]
    = False,
    results: Annotated[Path | None, typer.Option(
        help="Folder to rewrite (default: results/, or results/quick/ with --quick).")] = None,
    work: Annotated[Path, typer.Option(help="Folder for datasets and models.")] = Path("runs"),
    seed: Annotated[int, typer.Option(help="Master seed of every stage.")] = 0,
    workers: Annotated[int | None, typer.Option(
        min=1, help="Worker processes for collection and evaluation (default: all cores); "
                    "the results do not depend on it.")] = None,
    resume: Annotated[bool, typer.Option(
        help="Reuse finished datasets in WORK and resume interrupted collections.")] = False,
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """Run the whole pipeline from scratch: demo, collect, train, sweep, RMSE study, both
    protocols for every policy, sensor-noise rerun; rewrite the results folder and its
    README (our numbers beside the paper's)."""

    from learners.data.collect import DatasetError
    from learners.studies.reproduce import ReproduceSizes
    from learners.studies.reproduce import reproduce as run

    resolved = _config(config, set_)
    sizes = ReproduceSizes.quick() if quick else ReproduceSizes()
    target = results or (Path("results/quick") if quick else Path("results"))
    for folder in (target, work):
        if folder.exists() and not folder.is_dir():
            raise typer.BadParameter(f"{folder} is a file, not a folder")
    progress = _ProgressBars(leave=False)

    command = " ".join(["pih reproduce", *(["--quick"] if quick else []),
                        *([f"--config {config}"] if config else []),
                        *(f"--set {quote(pair)}" for pair in set_ or []), f"--seed {seed}"])
    with _command_errors((FileExistsError, DatasetError),
                         "interrupted; rerun with --resume to reuse the finished datasets",
                         progress):
        run(target, work / ("quick" if quick else "full"), sizes, seed=seed, workers=workers,
            resume=resume, command=command, log=typer.echo, progress=progress, config=resolved)


@app.command()
def variants(
    episodes: Annotated[int | None, typer.Option(
        min=1, help="Known-location episodes per cell (policy x variant; default: the "
                    "spec's, 200).")] = None,
    probes: Annotated[int | None, typer.Option(
        min=20, help="Probes of each training set (nominal, randomized, each variant; "
                     "default: the spec's, 1200).")] = None,
    variant: Annotated[list[str] | None, typer.Option(
        help="Only these variants (repeatable; default: all, see peg_env/presets/).")] = None,
    results: Annotated[Path, typer.Option(help="Folder for VARIANTS.md and the figure.")]
    = Path("results"),
    out: Annotated[Path | None, typer.Option(
        help="Work folder of the sweep's stages (default: runs/sweeps/variants); a rerun "
             "resumes it by content.")] = None,
    seed: Annotated[int | None, typer.Option(
        help="Seed of the training sets and episodes (default: the spec's, 0).")] = None,
    spec: Annotated[Path, typer.Option(
        help="The sweep spec of the table (grid of variants, trainings, policies).")]
    = Path("configs/sweeps/variants.yaml"),
    filter_spec: Annotated[Path, typer.Option(
        help="The contact filter's sweep spec (issue 20): its policy's column, on the rows "
             "both specs list (default: contact-filter-calibrated, the policy of the "
             "target; configs/sweeps/contact-filter.yaml is the default filter's).")]
    = Path("configs/sweeps/contact-filter-calibrated.yaml"),
    no_filter: Annotated[bool, typer.Option(
        "--no-filter", help="Leave the contact-filter column out.")] = False,
    filter_only: Annotated[bool, typer.Option(
        "--filter-only", help="Recompute only the contact filter's column (its sweep in "
                              "OUT-filter, without --out in runs/sweeps/<the filter spec's "
                              "name>) and keep every other column as RESULTS/variants.json "
                              "holds it: that column's time alone, not about 2 h more.")] = False,
    config: ConfigOption = None,
    set_: SetOption = None,
    workers: Annotated[int | None, typer.Option(
        min=1, help="Stages at once (default: all cores, or every CPU of the cluster); the "
                    "table does not depend on it.")] = None,
    backend: Annotated[str | None, typer.Option(
        help="ray (default when installed) or local (spawned processes).")] = None,
    address: Annotated[str | None, typer.Option(
        help="An existing Ray cluster (auto or host:port); default: a private local Ray.")]
    = None,
) -> None:
    """Every policy on every task variant: lfd, analytic, spiral, the privileged oracle (a
    ceiling: it knows where the peg tip is), and gp-sign / gp-regression trained on nominal,
    on randomized and on the variant's own probes ("matched"). Runs the sweep SPEC on the
    sweep engine (resumable by content, Ray or local processes), then writes VARIANTS.md
    (successes with Wilson intervals), variants.json and fig_variants.png into RESULTS."""
    from learners.data.collect import DatasetError
    from learners.runtime.stages import Stages
    from learners.studies.sweep import SweepError, SweepSpecError
    from learners.studies.variants import refresh_filter_column, run_variant_table, variants_spec

    if backend is not None and backend not in ("ray", "local"):
        raise typer.BadParameter(f"--backend must be ray or local, got {backend!r}")
    if filter_only and no_filter:
        raise typer.BadParameter("--filter-only and --no-filter exclude each other")
    spec, filter_spec = _shipped_spec(spec), _shipped_spec(filter_spec)
    for path in (spec, *([] if no_filter else [filter_spec])):
        if not path.is_file():
            raise typer.BadParameter(f"no such sweep spec: {path}")
    overrides = {key.replace("__", "."): value for key, value in _overrides(set_).items()}
    try:
        parsed = variants_spec(spec, episodes=episodes, probes=probes, seed=seed,
                               variants=variant, config=config, overrides=overrides)
        filter_parsed = (None if no_filter else
                         variants_spec(filter_spec, seed=seed, config=config,
                                       overrides=overrides, episodes=episodes, probes=probes))
    except (SweepSpecError, ValueError) as exc:
        raise typer.BadParameter(str(exc)) from None
    progress = _ProgressBars(lambda name: "stages", unit="stage", leave=False)
    stages = Stages(typer.echo, progress)
    command = " ".join(["pih variants", *([f"--episodes {episodes}"] if episodes else []),
                        *([f"--probes {probes}"] if probes else []),
                        *(f"--variant {v}" for v in variant or []),
                        *([f"--config {config}"] if config else []),
                        *(f"--set {quote(pair)}" for pair in set_ or [])])
    with _command_errors((DatasetError,), "interrupted; the finished stages are kept: rerun "
                         "the same command to resume", progress):
        try:
            if filter_only:
                assert filter_parsed is not None
                table = refresh_filter_column(results, filter_parsed, out, workers, backend,
                                              address, stages, command + " --filter-only")
            else:
                table = run_variant_table(results, parsed, out, workers, backend, address,
                                          stages, command, filter_spec=filter_parsed)
        except (SweepError, FileNotFoundError) as exc:
            progress.close()
            typer.echo(f"Error: {exc}", err=True)
            raise typer.Exit(1) from None
    typer.echo(f"wrote {results / 'VARIANTS.md'}; discriminating variants: "
               f"{', '.join(table['discriminating']) or 'none'}")


@app.command("sensor-study")
def sensor_study(
    out: Annotated[Path, typer.Option(
        help="Work folder (probes, the two models, one JSON per evaluation); a rerun "
             "resumes it.")] = Path("runs/sensor-study"),
    results: Annotated[Path, typer.Option(
        help="Folder for SENSOR_ROBUSTNESS.md, sensor_robustness.json and the figure.")]
    = Path("results"),
    sweep_episodes: Annotated[int, typer.Option(
        min=1, help="Episodes per policy at each noise and step multiple, and under each "
                    "preset for the std-scaled GPs (the comparison).")] = 50,
    preset_episodes: Annotated[int, typer.Option(
        min=1, help="Episodes per policy under each sensor preset (the target's 200).")] = 200,
    probes: Annotated[int, typer.Option(
        min=20, help="Noise-free nominal training probes.")] = 1200,
    workers: Annotated[int | None, typer.Option(
        min=1, help="Processes per evaluation (default: all cores); results do not depend "
                    "on it.")] = None,
) -> None:
    """The policies under the wrist sensor (issue 21): success of analytic, gp-sign and
    gp-regression against noise σ (0-3x the Robotiq FT 300's) and quantisation step, and under
    every sensor preset (real-sensor, ft300, mini45, hex-e), with the GPs trained on noise-free
    nominal probes the old way (inputs scaled by their training std) and the new way (the input
    floor). Writes SENSOR_ROBUSTNESS.md, sensor_robustness.json, fig_sensor_robustness.png."""
    from learners.data.collect import DatasetError
    from learners.studies.sensor_robustness import StudySettings, run_sensor_study

    settings = StudySettings(sweep_episodes=sweep_episodes, preset_episodes=preset_episodes,
                             probes=probes)
    progress = _ProgressBars(unit="episode", leave=False)
    command = " ".join(["pih sensor-study",
                        *([f"--sweep-episodes {sweep_episodes}"] if sweep_episodes != 50 else []),
                        *([f"--preset-episodes {preset_episodes}"]
                          if preset_episodes != 200 else []),
                        *([f"--probes {probes}"] if probes != 1200 else [])])
    with _command_errors((DatasetError,), "interrupted; finished evaluations are kept in "
                         f"{out}: rerun the same command to resume", progress):
        run_sensor_study(settings, out, results, workers, progress, typer.echo, command)
    from learners.reporting.results_readme import write_results_readme

    typer.echo(f"wrote {results / 'SENSOR_ROBUSTNESS.md'}, {write_results_readme(results)}")


@app.command()
def sweep(
    spec: Annotated[Path, typer.Argument(
        metavar="SPEC", help="Sweep spec (YAML; format in learners/studies/sweep.py and the "
             "README), e.g. configs/sweeps/sample-efficiency.yaml.")],
    out: Annotated[Path | None, typer.Option(
        help="Work folder of the cells (default: runs/sweeps/NAME); a rerun resumes it.")]
    = None,
    results: Annotated[Path | None, typer.Option(
        help="Also write the aggregate here as name.json, NAME.md and fig_name.png, - as _ "
             "(e.g. sample_efficiency.json; default: the spec's `results`, if it has one).")]
    = None,
    workers: Annotated[int | None, typer.Option(
        min=1, help="Cells at once (default: all cores, or every CPU of the cluster). The "
                    "results do not depend on it.")] = None,
    backend: Annotated[str | None, typer.Option(
        help="ray (default when installed: Ray tasks) or local (spawned processes). The "
             "results do not depend on it.")] = None,
    address: Annotated[str | None, typer.Option(
        help="An existing Ray cluster (`ray start --head`): auto or host:port. Default: a "
             "private local Ray, started and stopped here.")] = None,
) -> None:
    """Run a grid of collect -> train -> evaluate cells (configs x seeds x training sizes,
    every listed policy) and aggregate them into one JSON, a Markdown table and a figure.
    Every stage is kept in OUT by content: rerun the same command to resume."""
    from learners.runtime.stages import Stages
    from learners.studies.sweep import (
        SweepError,
        SweepSpecError,
        load_spec,
        pooled_table,
        run_sweep,
    )

    if backend is not None and backend not in ("ray", "local"):
        raise typer.BadParameter(f"--backend must be ray or local, got {backend!r}")
    if address is not None and backend == "local":
        raise typer.BadParameter("--address needs --backend ray")
    try:
        parsed = load_spec(spec)
    except SweepSpecError as exc:
        raise typer.BadParameter(str(exc)) from None
    progress = _ProgressBars(lambda name: "cells", unit="cell", leave=False)
    command = " ".join(["pih sweep", str(spec), *([f"--out {out}"] if out else [])])
    with _command_errors((), "interrupted; the finished stages are kept: rerun the same "
                         "command to resume", progress):
        try:
            done = run_sweep(parsed, out, results=results, workers=workers, backend=backend,
                             address=address, stage=Stages(typer.echo, progress),
                             log=typer.echo, command=command)
        except SweepError as exc:  # a failure while running (exit 1), not a usage error
            progress.close()
            typer.echo(f"Error: {exc}", err=True)
            raise typer.Exit(1) from None
    typer.echo(pooled_table(done.aggregate))
    typer.echo("wrote " + ", ".join(str(path) for path in done.files))


RL_EXTRA = ("needs the [rl] extra: pip install torch --index-url "
            "https://download.pytorch.org/whl/cpu, then pip install -e \".[rl]\"")
ContactModelOption = Annotated[str, typer.Option(
    help="Contact model of the training env: fast (default; measured equivalent on the nominal "
         "task, results/CONTACT_EQUIVALENCE.md) or reference.")]
ApproachOption = Annotated[str, typer.Option(
    help="How episodes start: hover (default; at rest at the hover pose) or dmp (after the "
         "DMP approach, the same every episode).")]
MemoryOption = Annotated[str, typer.Option(
    help="What the agent remembers over an episode: none (the last wrench only), correction "
         "(episode.observe_correction: the accumulated correction and probe index appended to "
         "the observation), stack (the last --history (wrench, action) pairs, zero-padded at "
         "the episode's start) or lstm (sb3-contrib RecurrentPPO, MlpLstmPolicy; ppo only).")]
HistoryOption = Annotated[int, typer.Option(
    min=1, max=64, help="With --memory stack: (wrench, action) pairs the agent sees.")]
HpOption = Annotated[list[str] | None, typer.Option(
    "--hp", help="Override a hyper-parameter, KEY=VALUE (YAML value), e.g. --hp "
                 "learning_rate=3e-4 --hp net_arch=[256,256]; defaults in learners/models/rl.py "
                 "(HYPERPARAMETERS). Repeatable.")]


def _rl_config(config: Path | None, sets: list[str] | None, contact_model: str,
               approach: str) -> Any:
    """The training configuration: --config/--set, then the explicit contact model and
    approach (which --set may not name, so that a run records one choice)."""
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        raise typer.BadParameter(f"this command {RL_EXTRA}") from None
    from learners.models.rl import RLError, training_config

    clash = sorted(set(_overrides(sets)) & {"model", "contact__model", "mode", "approach__mode"})
    if clash:
        raise typer.BadParameter(f"set the contact model and approach with --contact-model and "
                                 f"--approach, not --set ({', '.join(clash)})")
    try:
        return training_config(_config(config, sets), contact_model, approach)
    except RLError as exc:
        raise typer.BadParameter(str(exc)) from exc


def _hyperparameters(pairs: list[str] | None) -> dict[str, Any]:
    import yaml

    out: dict[str, Any] = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep:
            raise typer.BadParameter(f"--hp expects KEY=VALUE, got {pair!r}")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError:
            raise typer.BadParameter(f"--hp {pair!r}: the value is not valid YAML") from None
    return out


@app.command("train-rl")
def train_rl_command(
    algo: Annotated[str, typer.Option(
        help="sac (Soft Actor-Critic: off-policy, replays every probe) or ppo (on-policy).")]
    = "sac",
    probes: Annotated[int, typer.Option(
        min=1, help="Total training probes (env steps), those of earlier runs in OUT included.")]
    = 5000,
    seed: Annotated[int, typer.Option(min=0, help="Seed of the networks, exploration and "
                                                  "episodes.")] = 0,
    out: Annotated[Path | None, typer.Option(
        help="Run folder (default: runs/rl-ALGO); rerunning the same command continues it.")]
    = None,
    workers: Annotated[int, typer.Option(
        min=1, help="Env processes stepping in parallel; the run depends on it (and on the "
                    "seed and checkpoint interval), nothing else.")] = 1,
    checkpoint_every: Annotated[int, typer.Option(
        min=1, help="Probes between checkpoints (resumable state and an exported policy).")]
    = 500,
    contact_model: ContactModelOption = "fast",
    approach: ApproachOption = "hover",
    memory: MemoryOption = "none",
    history: HistoryOption = 4,
    hp: HpOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """Train an RL agent (Stable-Baselines3 SAC or PPO) on PegInHole-v0.

    The agent acts in [-1, 1] (rescaled to ±episode.max_action_m) and sees the wrench divided
    by fixed physical scales (forces by the GAC's contact force v(1-γ)/K_a, moments by that
    times the peg radius); the reward is the env's. Every --checkpoint-every probes the run
    folder gets a resumable checkpoint and the actor exported as a pickle-free numpy file
    (policies/, latest: OUT/policy.npz); a killed run rerun with the same command continues
    from its last checkpoint to --probes. Evaluate it with `pih evaluate --policy rl --model
    OUT` under the same configuration (the command is printed at the end).
    """
    resolved = _rl_config(config, set_, contact_model, approach)
    from tqdm import tqdm

    from learners.models.rl import RLError, RLSettings, read_run, train_rl

    out = out or Path(f"runs/rl-{algo}" + ("" if memory == "none" else f"-{memory}"))
    settings = RLSettings(algo, seed, workers, checkpoint_every, _hyperparameters(hp), memory,
                          history)
    try:
        settings.check(probes)
        before = read_run(out)
    except RLError as exc:
        raise typer.BadParameter(str(exc)) from exc
    start_probes = before.probes_done if before else 0
    bar = tqdm(total=probes, initial=min(start_probes, probes), unit="probe",
               desc=f"train-rl {algo}")

    def progress(done: int, total: int) -> None:
        bar.update(done - bar.n)

    def interrupted() -> str:
        kept = read_run(out)
        return (f"interrupted; the last checkpoint ({kept.probes_done if kept else 0} probes) "
                "is kept: rerun the same command to continue")

    start = time.perf_counter()
    with _command_errors((RLError,), interrupted, bar):
        run = train_rl(out, probes, settings, resolved, progress=progress)
    wall = time.perf_counter() - start
    trained = run.probes_done - start_probes
    if trained <= 0:
        typer.echo(f"{out} already has {run.probes_done} probes (>= --probes {probes}); "
                   "nothing to train")
    else:
        training_s = sum(h["wall_s"] for h in run.state["history"] if h["start"] >= start_probes)
        typer.echo(f"trained {trained} probes in {wall:.0f} s ({trained / training_s:.1f} "
                   f"probes/s while training, {workers} worker(s)); {run.probes_done} in total")
    sets = [f"--set model={contact_model}", f"--set mode={approach}", *(f"--set {quote(p)}" for p in
                                                                        set_ or [])]
    if memory == "correction":
        sets.append("--set observe_correction=true")
    typer.echo(f"wrote {run.policy_path}; evaluate with: pih evaluate --policy rl --model {out}"
               + (f" --config {config}" if config else "") + " " + " ".join(sets))


@app.command("rl-study", context_settings={"allow_extra_args": True})
def rl_study_command(
    ctx: typer.Context,
    algo: Annotated[list[str] | None, typer.Option(
        help="Algorithms, e.g. --algo sac ppo (default sac).")] = None,
    seeds: Annotated[list[int] | None, typer.Option(
        help="Seeds, e.g. --seeds 0 1 2 (default 0 1 2).")] = None,
    probes: Annotated[int, typer.Option(min=1, help="Training probes per run.")] = 20000,
    eval_every: Annotated[int, typer.Option(
        min=1, help="Probes between evaluated checkpoints (the runs' checkpoint interval).")]
    = 500,
    episodes: Annotated[int, typer.Option(
        min=1, help="Known-location evaluation episodes per checkpoint (the same ones for "
                    "every checkpoint).")] = 100,
    eval_seed: Annotated[int, typer.Option(help="Seed of the evaluation episodes (1000: those "
                                                "of the sample-efficiency sweep).")] = 1000,
    workers: Annotated[int, typer.Option(
        min=1, help="Env processes for training and evaluation.")] = 1,
    out: Annotated[Path, typer.Option(help="Folder of the runs (OUT/ALGO-seedS); a rerun "
                                           "resumes them.")] = Path("runs/rl"),
    results: Annotated[Path, typer.Option(
        help="Folder for RL.md, fig_rl_vs_gp.png and rl_study.json.")] = Path("results"),
    sample_efficiency: Annotated[Path | None, typer.Option(
        help="GP rows to compare with (default RESULTS/sample_efficiency.json from pih sweep; "
             "RL only if absent): those of the sweep's preset named like --config, or without "
             "a preset.")] = None,
    contact_model: ContactModelOption = "fast",
    approach: ApproachOption = "hover",
    memory: Annotated[list[str] | None, typer.Option(
        help="Memories, e.g. --memory none stack lstm (default none): none, correction, stack, "
             "lstm (see pih train-rl --help; lstm runs with ppo only). Every algorithm with "
             "every memory.")] = None,
    history: HistoryOption = 4,
    tuned: Annotated[Path | None, typer.Option(
        help="Hyper-parameters from a search (results/rl_search.json of pih rl-search): each "
             "method trains with its winner (--hp on top).", exists=True, dir_okay=False)]
    = None,
    report_only: Annotated[bool, typer.Option(
        help="Train nothing: evaluate and report what the run folders have committed (runs "
             "short of --probes are marked partial in RL.md).")] = False,
    hp: HpOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """Learning curves of RL against the GP policies' training-set sizes.

    Trains every algorithm and seed with `pih train-rl` (resuming, a checkpoint every
    --eval-every probes), evaluates every checkpoint's exported policy on the same fixed
    known-location episodes (success with Wilson interval, probes per insertion; one JSON per
    checkpoint, so a rerun repeats nothing), and writes RL.md (probes needed for 90 % and 99 %
    success per method and seed), fig_rl_vs_gp.png and rl_study.json into RESULTS.
    """
    resolved = _rl_config(config, set_, contact_model, approach)
    from learners.models.rl import MEMORIES, RLError
    from learners.runtime.stages import Stages
    from learners.studies.rl_study import method_name, run_rl_study, study_methods

    # `--seeds 0 1 2 --algo sac ppo --memory none stack`: click leaves 1, 2, ppo and stack as
    # extra arguments
    extra_seeds = [int(a) for a in ctx.args if a.isdigit()]
    extra_algos = [a for a in ctx.args if a in ("sac", "ppo")]
    extra_memories = [a for a in ctx.args if a in MEMORIES]
    unexpected = [a for a in ctx.args if not a.isdigit() and a not in ("sac", "ppo", *MEMORIES)]
    if unexpected:
        raise typer.BadParameter(f"unexpected arguments {unexpected}")
    chosen_seeds = [*(seeds if seeds is not None else ([] if extra_seeds else [0, 1, 2])),
                    *extra_seeds]
    algos = [*(algo or ([] if extra_algos else ["sac"])), *extra_algos]
    memories = [*(memory or ([] if extra_memories else ["none"])), *extra_memories]
    bad = [m for m in memories if m not in MEMORIES]
    if bad:
        raise typer.BadParameter(f"memory must be one of {MEMORIES}, got {bad}")
    overrides = _hyperparameters(hp)
    winners: dict[str, Any] = {}
    if tuned is not None:
        winners = {k: v for k, v in json.loads(tuned.read_text(encoding="utf-8")).get(
            "winners", {}).items() if v}
    hyperparameters = {}
    for a, m in study_methods(algos, memories, history):
        name = method_name(a, m, history)
        hyperparameters[name] = {**winners.get(name, {}), **overrides}
    command = " ".join(["pih rl-study", *(f"--algo {a}" for a in algos),
                        *(f"--memory {m}" for m in memories if memories != ["none"]),
                        *([f"--history {history}"] if "stack" in memories else []),
                        "--seeds", *map(str, chosen_seeds), f"--probes {probes}",
                        f"--eval-every {eval_every}",
                        *([f"--episodes {episodes}"] if episodes != 100 else []),
                        *([f"--eval-seed {eval_seed}"] if eval_seed != 1000 else []),
                        f"--workers {workers}",
                        f"--contact-model {contact_model}", f"--approach {approach}",
                        *([f"--tuned {tuned}"] if tuned else []),
                        *([f"--sample-efficiency {sample_efficiency}"]
                          if sample_efficiency else []),
                        *(f"--hp {quote(p)}" for p in hp or []),
                        *([f"--config {config}"] if config else []),
                        *(f"--set {quote(p)}" for p in set_ or []),
                        *([f"--out {out}"] if out != Path("runs/rl") else []),
                        *([f"--results {results}"] if results != Path("results") else [])])
    progress = _ProgressBars(leave=False)
    stages = Stages(typer.echo, progress)
    with _command_errors((RLError,), "interrupted; finished checkpoints and evaluations are "
                         "kept: rerun the same command to continue", progress):
        study = run_rl_study(out, results, algos, chosen_seeds, probes, eval_every, workers,
                             episodes, eval_seed, resolved, hyperparameters,
                             sample_efficiency, config, command, stages, progress,
                             memories=memories, history=history, report_only=report_only)
    typer.echo(f"wrote {results / 'RL.md'}, fig_rl_vs_gp.png and rl_study.json "
               f"({len(study['methods'])} method(s) × {len(study['seeds'])} seed(s))")


@app.command("rl-report")
def rl_report_command(
    sources: Annotated[list[str], typer.Argument(
        help="Results folders of earlier `pih rl-study` runs (or their rl_study.json), each "
             "optionally with the methods to take: FOLDER:METHOD[,METHOD], e.g. "
             "results/rl_final:sac results/rl_final_ppo_lsi.", show_default=False)],
    results: Annotated[Path, typer.Option(
        help="Folder for the combined RL.md, fig_rl_vs_gp.png and rl_study.json (its "
             "rl_notes.md, if any, is included).")] = Path("results"),
    sample_efficiency: Annotated[Path | None, typer.Option(
        help="GP rows to compare with (default RESULTS/sample_efficiency.json).")] = None,
) -> None:
    """One RL report from the finished runs of several `pih rl-study` reports.

    Methods trained by separate commands (their own hyper-parameters, seeds run as separate
    processes) are reported together without training or evaluating anything again: the
    curves come from each report's rl_study.json, which must have evaluated alike (config
    hash, probe budget, checkpoint interval, episodes, evaluation seed). RL.md names the
    command that trained each method.
    """
    from learners.models.rl import RLError
    from learners.studies.rl_study import merge_rl_studies, write_rl_report

    parsed: list[tuple[Path, list[str] | None]] = []
    for source in sources:
        folder, _, methods = source.partition(":")
        parsed.append((Path(folder), [m for m in methods.split(",") if m] or None))
    command = " ".join(["pih rl-report", *map(quote, sources),
                        *([f"--results {results}"] if results != Path("results") else []),
                        *([f"--sample-efficiency {sample_efficiency}"]
                          if sample_efficiency else [])])
    with _command_errors((RLError,), "interrupted; rerun the same command (each file is "
                         "written whole or not at all)"):
        study = merge_rl_studies(parsed, command)
        write_rl_report(study, results, sample_efficiency, study.get("gp_preset"))
    typer.echo(f"wrote {results / 'RL.md'}, fig_rl_vs_gp.png and rl_study.json "
               f"({', '.join(study['methods'])}; {len(study['seeds'])} seed(s))")


@app.command("results-readme")
def results_readme_command(
    results: Annotated[Path, typer.Option(
        help="The results folder whose README.md to rewrite.")] = Path("results"),
) -> None:
    """Rewrite RESULTS/README.md from the study files in the folder, nothing run.

    The studies rewrite it themselves when they finish; this is for records written by
    `pih evaluate --results RESULTS/contact_filter_<suffix>/ROW` (the contact-filter policies
    measured row by row), which does not.
    """
    from learners.reporting.results_readme import write_results_readme

    if not results.is_dir():
        raise typer.BadParameter(f"{results} is not a folder", param_hint="--results")
    typer.echo(f"wrote {write_results_readme(results)}")


@app.command("rl-search")
def rl_search_command(
    algo: Annotated[str, typer.Option(help="sac or ppo.")] = "sac",
    memory: MemoryOption = "none",
    history: HistoryOption = 4,
    trials: Annotated[int, typer.Option(
        min=1, help="Finished trials to reach (a rerun continues up to it).")] = 30,
    probes: Annotated[int, typer.Option(
        min=2, help="Training probes per trial (even for sac, a multiple of 1000 for ppo; a "
                    "checkpoint halfway).")] = 2000,
    episodes: Annotated[int, typer.Option(
        min=1, help="Held-out known-location episodes scoring each trial.")] = 50,
    eval_seed: Annotated[int, typer.Option(
        help="Seed of the held-out episodes (not the study's 1000).")] = 2000,
    seed: Annotated[int, typer.Option(min=0, help="Training seed of every trial.")] = 0,
    sampler_seed: Annotated[int, typer.Option(min=0, help="Seed of the TPE sampler.")] = 0,
    out: Annotated[Path, typer.Option(
        help="Search folder (OUT/METHOD: optuna.db, trials/); a rerun resumes it.")]
    = Path("runs/rl-search"),
    results: Annotated[Path, typer.Option(
        help="Folder for rl_search.json and RL_SEARCH.md (every method searched under "
             "OUT).")] = Path("results"),
    report_only: Annotated[bool, typer.Option(
        help="Run no trial: write RESULTS/rl_search.json and RL_SEARCH.md from what OUT holds "
             "(a search short of --trials is marked partial).")] = False,
    also_search: Annotated[list[str] | None, typer.Option(
        help="An optional dimension to search as well, e.g. --also-search log_std_init (PPO's "
             "starting log-std of its Gaussian, unit actions, in [-3, 0]; left out of the "
             "committed searches).")] = None,
    contact_model: ContactModelOption = "fast",
    approach: ApproachOption = "hover",
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """Search an RL method's hyper-parameters with Optuna (TPE), resumably.

    Each trial trains `pih train-rl` on a fixed probe budget with the method's seed and is
    scored by its final actor's success on held-out episodes. Searched: learning rate, batch,
    network width, gamma, target entropy (SAC) or entropy coefficient, rollout, epochs and GAE
    lambda (PPO), updates per probe (SAC), reward scale, and the LSTM width (lstm). The study
    is an Optuna SQLite storage under OUT; a killed search rerun with the same command reruns
    the trial in progress from its checkpoint and asks what an uninterrupted search would; a
    method with no folder under OUT starts from the finished trials RESULTS/rl_search.json
    holds for it (searched on another machine) and continues as that search would. The
    space, every trial and the winners go to RESULTS/rl_search.json and RL_SEARCH.md; train
    with the winners by `pih rl-study --tuned RESULTS/rl_search.json`.
    """
    resolved = _rl_config(config, set_, contact_model, approach)
    try:
        import optuna  # noqa: F401
    except ImportError:
        raise typer.BadParameter("this command needs optuna: pip install -e \".[rl]\"") \
            from None
    from learners.models.rl import RLError
    from learners.studies.rl_search import (
        SearchError,
        check_search,
        run_search,
        write_search_report,
    )

    try:
        check_search(algo, memory, probes, trials, episodes, also_search or ())
    except SearchError as exc:
        raise typer.BadParameter(str(exc)) from exc
    command = " ".join(["pih rl-search", f"--algo {algo}", f"--memory {memory}",
                        *([f"--history {history}"] if memory == "stack" else []),
                        f"--trials {trials}", f"--probes {probes}", f"--episodes {episodes}",
                        f"--eval-seed {eval_seed}", f"--seed {seed}",
                        f"--sampler-seed {sampler_seed}",
                        *(f"--also-search {name}" for name in also_search or []),
                        f"--contact-model {contact_model}",
                        f"--approach {approach}", *([f"--config {config}"] if config else []),
                        *(f"--set {quote(p)}" for p in set_ or []),
                        *([f"--out {out}"] if out != Path("runs/rl-search") else []),
                        *([f"--results {results}"] if results != Path("results") else [])])
    with _command_errors((RLError, SearchError), "interrupted; finished trials are kept and "
                         "the trial in progress resumes from its checkpoint: rerun the same "
                         "command to continue"):
        if report_only:
            from learners.studies.rl_search import method_folder, method_name, method_summary

            folder = method_folder(out, method_name(algo, memory, history))
            if not (folder / "search.json").is_file():
                raise SearchError(f"{folder} holds no search")
            summary = method_summary(folder)
        else:
            summary = run_search(out, algo, memory, history, trials, probes, episodes,
                                 eval_seed, seed, sampler_seed, resolved, log=typer.echo,
                                 command=command, results=results, also=also_search or ())
        paths = write_search_report(out, results, target=trials, command=command)
    best = summary["best"]
    if best is None:
        typer.echo(f"{summary['method']}: no finished trial yet")
        typer.echo(f"wrote {paths['json']} and {paths['md']}")
        return
    typer.echo(f"{summary['method']}: {summary['finished']} trials; best trial "
               f"{best['number']} ({best['successes']}/{best['episodes']}): "
               f"{best['hyperparameters']}")
    typer.echo(f"wrote {paths['json']} and {paths['md']}")


@app.command()
def bench(
    repeats: Annotated[int, typer.Option(min=1, help="Runs per figure (medians).")] = 3,
    probes: Annotated[int, typer.Option(min=10, help="Probes for collect/train.")] = 1200,
    soak: Annotated[int, typer.Option(min=10, help="Probes in the memory/throughput soak.")]
    = 10000,
    eval_episodes: Annotated[int, typer.Option(
        min=10, help="Known-location episodes of gp-regression in the parallel evaluation.")]
    = 1000,
    eval_workers: Annotated[int, typer.Option(
        min=1, help="Worker processes of the parallel evaluation.")] = 2,
    only: Annotated[str | None, typer.Option(
        help="Comma-separated sections to run: raw, env, collect, evaluate, transient, soak, "
             "contact, sweep (needs [ray]), rl (needs [rl]) (default: all).")] = None,
    out: Annotated[Path, typer.Option(
        help="Report file (relative to the current directory).", dir_okay=False)]
    = Path("results/BENCHMARKS.md"),
) -> None:
    """Benchmarks: probe throughput vs the raw mj_step limit, collect/train cost, parallel
    evaluation of 1,000 episodes, the transient policy, a soak, the contact models, sweep cells
    per minute on Ray and RL training probes/s."""
    import sys

    root = Path(__file__).resolve().parent  # benchmarks/ is in the checkout, not the wheel
    if not (root / "benchmarks" / "run.py").is_file():
        raise typer.BadParameter("pih bench runs from a source checkout (benchmarks/ is not "
                                 "installed with the package)")
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    from benchmarks.run import SECTIONS, main

    chosen = [s.strip() for s in (only or ",".join(SECTIONS)).split(",") if s.strip()]
    unknown = sorted(set(chosen) - set(SECTIONS))
    if unknown or not chosen:
        raise typer.BadParameter(f"--only: unknown sections {unknown}; choose from "
                                 f"{', '.join(SECTIONS)}")
    main(["--repeats", str(repeats), "--probes", str(probes), "--soak", str(soak),
          "--eval-episodes", str(eval_episodes), "--eval-workers", str(eval_workers),
          "--only", ",".join(chosen), "--out", str(out)])


if __name__ == "__main__":
    app()
