"""`pih sensor-study`: how the policies hold up under the wrist sensor (issue 21).

Success against the sensor's noise σ and quantisation step (multiples of the Robotiq FT 300's
public figures, `peg_env/presets/ft300.yaml`) and under every sensor preset, for the closed form
and for gp-sign / gp-regression trained on noise-free nominal probes two ways: the old input
scaling (training std alone, `input_floor=None`) and the new one (the input floor of
`learners.models.gp`). The probes are collected once; each (condition, model) evaluation is one
JSON file in the work folder, so an interrupted study resumes where it stopped.
"""

from __future__ import annotations

import json
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from learners.models.gp import DEFAULT_INPUT_FLOOR
from learners.reporting.results_readme import SENSOR_POLICIES, below_target, sensor_table
from peg_env.config import PegInHoleConfig, build_config, load_yaml, resolve_config_path
from peg_env.sensor import WRENCH_LABELS

__all__ = ["Condition", "StudySettings", "conditions", "run_sensor_study", "write_report"]

#: The two ways of training the GPs compared here: parameters of `MisalignmentModel`.
SCALINGS: dict[str, dict[str, Any]] = {"floor": {"input_floor": DEFAULT_INPUT_FLOOR},
                                       "std": {"input_floor": None}}
GP_POLICIES = ("gp-sign", "gp-regression")
NOISE_KEYS = ("force_noise_std_n", "torque_noise_std_nm")  # [N], [N·m]
STEP_KEYS = ("force_resolution_n", "torque_resolution_nm")  # [N], [N·m]


@dataclass(frozen=True)
class Condition:
    """One sensor to evaluate under: a multiple of the FT 300's noise or step, or a preset."""

    axis: str  # "noise", "step" or "preset"
    value: float  # multiple of the FT 300's figure (nan for a preset)
    preset: str | None  # the preset whose file is merged over the base config
    sensor: tuple[tuple[str, float], ...] = ()  # sensor keys set on top, [N] / [N·m]

    @property
    def key(self) -> str:
        return self.preset if self.axis == "preset" else f"{self.axis}-{self.value:g}x"


@dataclass(frozen=True)
class StudySettings:
    """What the study runs; the defaults are what results/ holds."""

    noise_multiples: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0, 3.0)  # [1] × FT 300 noise σ
    step_multiples: tuple[float, ...] = (1.0, 3.0, 10.0, 30.0)  # [1] × FT 300 transport step
    presets: tuple[str, ...] = ("real-sensor", "ft300", "mini45", "hex-e")
    sweep_episodes: int = 50  # [count] per policy and noise / step condition, and per preset
    # for the std-scaled models (a comparison, not the target)
    preset_episodes: int = 200  # [count] per policy and preset (the target)
    probes: int = 1200  # [count] nominal training probes (noise-free sensor)
    seed: int = 0  # collection, split and GP fit seed
    eval_seed: int = 0  # the variants table's episodes
    # Episodes from the hover pose (the DMP approach is the same under every sensor) on the fast
    # contact model (~1.5x probes/s; equivalent on the nominal geometry:
    # results/CONTACT_EQUIVALENCE.md), as the sample-efficiency sweep.
    base_set: dict[str, Any] = field(default_factory=lambda: {"approach__mode": "hover",
                                                              "contact__model": "fast"})


def ft300_figures() -> dict[str, float]:
    """The FT 300's noise σ and transport step, read from its preset (one source of truth)."""
    sensor = load_yaml(resolve_config_path("ft300"))["sensor"]
    return {k: float(sensor[k]) for k in (*NOISE_KEYS, *STEP_KEYS)}


def conditions(settings: StudySettings) -> list[Condition]:
    """Noise multiples (no quantisation), step multiples (no noise), then the presets."""
    ft = ft300_figures()
    out = [Condition("noise", m, None, tuple((k, m * ft[k]) for k in NOISE_KEYS))
           for m in settings.noise_multiples]
    out += [Condition("step", q, None, tuple((k, q * ft[k]) for k in STEP_KEYS))
            for q in settings.step_multiples]
    out += [Condition("preset", float("nan"), p) for p in settings.presets]
    return out


def condition_config(condition: Condition, settings: StudySettings) -> PegInHoleConfig:
    nested: dict[str, Any] = {}
    if condition.preset is not None:
        nested = load_yaml(resolve_config_path(condition.preset))
    overrides = {**settings.base_set,
                 **{f"sensor__{k}": v for k, v in condition.sensor}}
    return build_config(nested, **overrides)


def _train(settings: StudySettings, work: Path, workers: int | None,
           progress: Callable[[str, int, int], None] | None) -> dict[str, Path]:
    """The nominal probes (resumed if interrupted) and one model per scaling."""
    from learners.data.collect import collect_once, uniform_plan
    from learners.models.train import save_trained, train_model

    config = build_config({}, **settings.base_set)
    data_path = work / "collect.npz"
    dataset = collect_once(uniform_plan(config, settings.probes, settings.seed), data_path,
                           workers=workers, resume=True,
                           progress=progress and (lambda d, t: progress("collect", d, t)))
    paths = {}
    for name, params in SCALINGS.items():
        path = work / f"model-{name}.npz"
        if not path.exists():
            model, metrics = train_model(dataset, seed=settings.seed, **params)
            save_trained(model, metrics, dataset, path)
        paths[name] = path
    return paths


def _length_scales(kernel: Any) -> np.ndarray:
    """The RBF's length scales inside a fitted kernel (C * RBF [+ White])."""
    from sklearn.gaussian_process.kernels import RBF

    stack = [kernel]
    while stack:
        k = stack.pop()
        if isinstance(k, RBF):
            return np.broadcast_to(np.asarray(k.length_scale, dtype=float), (6,))
        stack += [getattr(k, name) for name in ("k1", "k2") if hasattr(k, name)]
    raise ValueError(f"no RBF in {kernel!r}")


def input_report(data_path: Path, seed: int) -> dict[str, Any]:
    """What the floor model reads: each GP's length scales in physical units (N, N·m; None
    for a component left out) and the held-out metrics with each read component removed
    (held at its training mean, so the floor leaves it out; the hyper-parameters re-searched).
    """
    from sklearn.exceptions import ConvergenceWarning

    from learners.data.collect import load_dataset
    from learners.data.splits import split_indices
    from learners.models.gp import MisalignmentModel

    dataset = load_dataset(data_path)
    mask = dataset.contact_mask
    W, D = dataset.wrench[mask], dataset.offset[mask]
    train, test = split_indices(len(W), 0.25, seed)

    def fit(Wx: np.ndarray) -> tuple[MisalignmentModel, dict[str, Any]]:
        # With the component that carries an axis removed, that axis's GPs have nothing left to
        # read and their amplitudes fall to the lower bound: such warnings are the finding, so
        # they are counted into the report instead of printed.
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConvergenceWarning)
            model = MisalignmentModel(random_state=seed, **SCALINGS["floor"]).fit(Wx[train],
                                                                                 D[train])
        unexplained = [str(w.message) for w in caught if "unexplained" in str(w.message)]
        return model, {**model.evaluate(Wx[test], D[test]), "unexplained_warnings": unexplained}

    full, metrics = fit(W)
    scales = {}
    for kind, gps in (("regressor", full.regressors_), ("classifier", full.classifiers_)):
        for axis, gp in zip("xy", gps, strict=True):
            physical = _length_scales(gp.kernel_) * full.x_scale_
            scales[f"{kind} {axis}"] = [float(v) if a else None
                                        for v, a in zip(physical, full.active_inputs_,
                                                        strict=True)]
    removed = {}
    for c, name in enumerate(WRENCH_LABELS):
        if full.active_inputs_[c]:
            held = W.copy()
            held[:, c] = W[train, c].mean()
            removed[name] = fit(held)[1]
    return {"std": W[train].std(axis=0).tolist(), "active": full.active_inputs_.tolist(),
            "length_scales": scales, "full": metrics, "removed": removed}


def run_sensor_study(settings: StudySettings, work: Path, results: Path | None = Path("results"),
                     workers: int | None = 1,
                     progress: Callable[[str, int, int], None] | None = None,
                     log: Callable[[str], None] = print,
                     command: str = "pih sensor-study") -> dict[str, Any]:
    """Run (or resume) every evaluation, then write the report into `results` (None: only
    return the aggregate); `command` is the one the report says regenerates it."""
    from learners.evaluation.evaluate import evaluate_policies

    work.mkdir(parents=True, exist_ok=True)
    models = _train(settings, work, workers, progress)
    rows = []
    for condition in conditions(settings):
        config = condition_config(condition, settings)
        for scaling, policies in (("floor", ("analytic", *GP_POLICIES)), ("std", GP_POLICIES)):
            episodes = (settings.preset_episodes if condition.axis == "preset"
                        and scaling == "floor" else settings.sweep_episodes)
            stem = f"eval-{condition.key}-{scaling}-{episodes}"
            path = work / f"{stem}.json"
            if not path.exists():
                start = time.perf_counter()
                with warnings.catch_warnings():  # trained noise-free on purpose
                    warnings.filterwarnings("ignore", message=".*loading anyway.*")
                    evaluate_policies(config, policies, "known-location", episodes,
                                      settings.eval_seed, model_path=models[scaling],
                                      force=True, workers=workers, results=work, stem=stem,
                                      progress=progress and (lambda n, d, t, k=stem: progress(
                                          f"{k} {n}", d, t)))
                log(f"{stem}: {time.perf_counter() - start:.0f} s")
            for summary in json.loads(path.read_text(encoding="utf-8"))["summaries"]:
                name = summary["policy"] if summary["policy"] == "analytic" \
                    else f"{summary['policy']} ({scaling})"
                rows.append({"condition": condition.key, "axis": condition.axis,
                             "value": None if condition.axis == "preset" else condition.value,
                             "policy": name, **{k: summary[k] for k in (
                                 "episodes", "successes", "success_rate", "wilson95",
                                 "failures")}})
    inputs_path = work / "inputs.json"
    if not inputs_path.exists():
        inputs_path.write_text(json.dumps(input_report(work / "collect.npz", settings.seed)),
                               encoding="utf-8")
    aggregate = {"settings": {**asdict(settings), "ft300": ft300_figures()},
                 "models": {k: _model_summary(p) for k, p in models.items()},
                 "inputs": json.loads(inputs_path.read_text(encoding="utf-8")),
                 "rows": rows}
    if results is not None:
        write_report(aggregate, results, command)
    return aggregate


def _model_summary(path: Path) -> dict[str, Any]:
    """What each model reads: its active inputs and held-out metrics."""
    from learners.models.gp import MisalignmentModel

    meta = MisalignmentModel.read_metadata(path)
    with np.load(path) as z:
        active = z["active_inputs"].astype(bool).tolist() if "active_inputs" in z.files else None
    return {"active_inputs": active,
            "held_out": {k: v for k, v in meta["held_out_metrics"].items()
                         if k != "fit_time_s"}}


POLICY_ORDER = SENSOR_POLICIES  # the report's columns


def write_report(aggregate: dict[str, Any], results: Path,
                 command: str = "pih sensor-study") -> None:
    """sensor_robustness.json, SENSOR_ROBUSTNESS.md and fig_sensor_robustness.png."""
    results.mkdir(parents=True, exist_ok=True)
    (results / "sensor_robustness.json").write_text(
        json.dumps(aggregate, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    (results / "SENSOR_ROBUSTNESS.md").write_text(markdown(aggregate, command),
                                                  encoding="utf-8")
    figure(aggregate, results / "fig_sensor_robustness.png")


def markdown(aggregate: dict[str, Any], command: str) -> str:
    s, ft = aggregate["settings"], aggregate["settings"]["ft300"]
    rows = aggregate["rows"]
    out = [
        "# The policies under the wrist sensor (issue 21)", "",
        f"Regenerate with `{command}`. GP models trained on {s['probes']} noise-free nominal "
        f"probes (seed {s['seed']}) two ways: **std**, inputs divided by their training std "
        "(the scaling before issue 21), and **floor**, the std but never less than the input "
        "floor (0.01 N, 0.001 N·m), components that vary less left out of the kernels "
        "(`learners.models.gp`). Known-location episodes from the hover pose (evaluation seed "
        f"{s['eval_seed']}: the variants table's episodes). A cell is successes/episodes and "
        "the Wilson 95 % interval.", "",
        "What each model reads (held-out probes, a quarter of the set):", "",
        "| scaling | inputs read | sign accuracy x, y | RMSE x, y (mm) |", "|---|---|---|---|"]
    for name, m in aggregate["models"].items():
        active = m["active_inputs"]
        read = (", ".join(w for w, a in zip(WRENCH_LABELS, active, strict=True) if a)
                if active else "all")
        h = m["held_out"]
        out.append(f"| {name} | {read} | {h['sign_acc_x']:.3f}, {h['sign_acc_y']:.3f} | "
                   f"{1e3 * h['rmse_x']:.2f}, {1e3 * h['rmse_y']:.2f} |")
    out += _inputs_section(aggregate["inputs"])
    out += ["", "## Every sensor preset", "",
            "The whole preset (sensor and robot repeatability) over the paper's parameters. "
            f"{s['preset_episodes']} episodes per cell for analytic and the floor models, "
            f"{s['sweep_episodes']} for the std models (the comparison).", ""]
    presets = [r for r in rows if r["axis"] == "preset"]
    out += sensor_table(presets, lambda r: r["condition"])
    for policy in ("gp-sign (floor)", "gp-regression (floor)"):
        low = below_target(presets, policy)
        out.append("")
        out.append(f"{policy}: >= 97.5 % under " + (
            "every preset." if not low else f"every preset but {', '.join(low)}."))
    out += ["", f"## Against noise and quantisation ({s['sweep_episodes']} episodes per cell)",
            "", f"Noise: Gaussian σ per sample, multiples of the FT 300's {ft[NOISE_KEYS[0]]} N "
            f"and {ft[NOISE_KEYS[1]]} N·m, no quantisation. Step: quantisation of every "
            f"component, multiples of the FT 300's transport step {ft[STEP_KEYS[0]]} N and "
            f"{ft[STEP_KEYS[1]]} N·m, no noise. Every other sensor key is off (a fresh sample "
            "per control tick). Figure: `fig_sensor_robustness.png`.", ""]
    out += sensor_table([r for r in rows if r["axis"] != "preset"],
                  lambda r: f"{r['axis']} × {r['value']:g}")
    return "\n".join(out) + "\n"


def _inputs_section(inputs: dict[str, Any]) -> list[str]:
    unit = ("N",) * 3 + ("N·m",) * 3
    out = ["", "## What the floor model reads", "",
           "Training std of each component and each GP's RBF length scale in physical units "
           "(– : left out, its training spread is below the floor). Then the held-out metrics "
           "with each read component removed (held at its training mean, hyper-parameters "
           "searched again).", "",
           "| | " + " | ".join(f"{w} [{u}]"
                              for w, u in zip(WRENCH_LABELS, unit, strict=True)) + " |",
           "|---|" + "---|" * 6,
           "| training std | " + " | ".join(f"{v:.2g}" for v in inputs["std"]) + " |"]
    # In the fit's order, not the dict's: sensor_robustness.json is written with sorted keys.
    order = [f"{kind} {axis}" for kind in ("regressor", "classifier") for axis in "xy"]
    for name in sorted(inputs["length_scales"], key=order.index):
        values = inputs["length_scales"][name]
        out.append(f"| {name} length scale | " + " | ".join(
            "–" if v is None else f"{v:.3g}" for v in values) + " |")
    out += ["", "| removed | sign accuracy x, y | RMSE x, y (mm) | fit warnings |",
            "|---|---|---|---|"]
    for name, m in [("nothing", inputs["full"]), *inputs["removed"].items()]:
        found = m.get("unexplained_warnings", [])
        out.append(f"| {name} | {m['sign_acc_x']:.3f}, {m['sign_acc_y']:.3f} | "
                   f"{1e3 * m['rmse_x']:.2f}, {1e3 * m['rmse_y']:.2f} | "
                   f"{_warning_summary(found)} |")
    return out


def _warning_summary(messages: Sequence[str]) -> str:
    """'none', or which GPs hit which bound (the removal fits' expected collapse)."""
    if not messages:
        return "none"
    parts = []
    for m in messages:
        model = m.split("]")[0].lstrip("[")
        what = "amplitude" if "constant_value" in m else "length scale"
        bound = "lower" if "lower bound" in m else "upper"
        parts.append(f"{model} {what} at its {bound} bound")
    return "; ".join(dict.fromkeys(parts))


def figure(aggregate: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ft = aggregate["settings"]["ft300"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    styles = {"analytic": ("k", "--"), "gp-sign (std)": ("tab:blue", ":"),
              "gp-sign (floor)": ("tab:blue", "-"), "gp-regression (std)": ("tab:orange", ":"),
              "gp-regression (floor)": ("tab:orange", "-")}
    for ax, axis, xlabel in (
            (axes[0], "noise", f"noise σ / FT 300's ({ft[NOISE_KEYS[0]]} N, "
                               f"{ft[NOISE_KEYS[1]]} N·m)"),
            (axes[1], "step", f"quantisation step / FT 300's ({ft[STEP_KEYS[0]]} N, "
                              f"{ft[STEP_KEYS[1]]} N·m)")):
        for policy, (color, line) in styles.items():
            pts = sorted((r["value"], r["success_rate"], *r["wilson95"])
                         for r in aggregate["rows"] if r["axis"] == axis and r["policy"] == policy)
            if not pts:
                continue
            x, y, lo, hi = (np.array(v) for v in zip(*pts, strict=True))
            ax.plot(x, 100 * y, line, color=color, marker="o", ms=3, label=policy,
                    zorder=3 if policy == "analytic" else 2)
            ax.fill_between(x, 100 * lo, 100 * hi, color=color, alpha=0.08)
        ax.set_xlabel(xlabel)
        if axis == "step":
            ax.set_xscale("log")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("success (%), Wilson 95 % band")
    axes[0].legend(fontsize=8)
    fig.suptitle("Trained on noise-free probes: std scaling (dotted) against the input floor")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
