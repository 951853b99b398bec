"""`pih sweep`: a grid of collect → train → evaluate pipelines, run on Ray or local processes.

A sweep is a grid over configs (variant presets and config keys), seeds and training-set
sizes; every cell of the grid collects its probes, trains the GP models on them and evaluates
every listed policy on one fixed list of episodes (the same for every cell). The spec is YAML:

    name: sample-efficiency        # letters, digits, . _ -; names the work folder and outputs
    config: null                   # base config: preset name or YAML path (null: the paper's)
    set: {contact.model: fast}     # config overrides applied to every cell (KEY: value)
    grid:
      preset: [null, tilted]       # optional: variant presets merged over `config` (null: none)
      set: {gamma: [0.4, 0.5]}     # optional: config key -> list of values, gridded
      train: [matched]             # optional: where each cell's model is trained: matched
                                   # (the cell's own config, the default), a preset, or null
                                   # (the base config), with `set` and the grid.set values;
                                   # PRESET@cad: that preset at the cell's CAD geometry
      probes: [50, 100, 200]       # training-set sizes (probes collected per cell), >= 20
      seed: [0, 1, 2]              # optional (default [0]): collection, split and fit seed
    policies: [gp-sign, gp-regression]
    baselines: [analytic, oracle]  # optional: model-free policies, one cell per config
    evaluate: {protocol: known-location, episodes: 100, seed: 1000}
    results: results               # optional: also copy the aggregate here (null: do not)

Every combination of the grid's lists is one cell (presets × set values × trains × probes ×
seeds), plus one cell of `baselines` per config.
`evaluate` defaults: known-location, the protocol's episode count, seed 1000 (apart from the
collection seeds, so no evaluation episode replays a training probe's draw). A spec is checked
whole before anything runs (`SweepSpecError`, one line naming the key): unknown keys, empty or
repeated grid values, unknown policies or presets, and every cell's config.

Layout under the work folder (`runs/sweeps/<name>` by default), each stage's output named by
its content and written atomically. A training is shared by every cell whose model it is
(the nominal model of every row of the variants table is trained once):

    cells/<config_hash>-seed<S>-n<N>-<plan>/collect.npz   a training: the probes
                                           /model-<recipe>.npz   the GP models (`pih train`)
                                           /eval-<key>.json, .md   a matched cell's evaluation
    cells/<config_hash>-on-<training folder>/eval-<key>.json   a cell trained elsewhere
    cells/<config_hash>-baselines/eval-<key>.json             a config's baselines
    aggregate.json, aggregate.md, fig_aggregate.png

`config_hash` is `PegInHoleConfig.config_hash()`; `<plan>` is the start of the collection
plan's fingerprint, which also covers what that hash leaves out (the sensor, which shapes the
probes); `<key>` fingerprints the config, policies, protocol, episode count, seed and GP
recipe (`learners.models.train.recipe_digest`, also in the model's file name). A rerun skips
every stage whose file is there, so changing the policies or episodes reuses the models; a
killed run loses at most the chunk of probes (25) or the stage in progress, which the rerun
(or Ray's retry of a dead worker's task) picks up from disk.

The aggregate (`aggregate.json`, and `<results>/<stem>.json`, `<STEM>.md`, `fig_<stem>.png`
with stem = name with - as _) depends only on the spec and the cells' files, not on the order
cells finish: interrupted and uninterrupted runs give equal aggregates. Keys: `schema_version`,
`spec` (normalised), `config_hashes` (list of {preset, set, config_hash}), `rows` (one per
cell and policy: preset, set (the cell's grid.set values), seed, train_probes, policy,
episodes, successes, success_rate, wilson_low, wilson_high, mean_probes_success,
mean_time_success_s, config_hash), `pooled` (seeds pooled: the same keys without seed, plus
seeds and the per-seed range of success rate and probes), `cells` (folder and held-out
metrics per cell) and `run` (backend, workers, wall times: the only part that varies between
runs). The figure (when the grid has two or more training sizes) shows success rate with
Wilson 95 % intervals and probes per insertion against training size, one line per policy,
seeds pooled (probes: the per-seed range as error bars).

Backends (`learners.runtime.ray_backend`): Ray core tasks, one per cell, on a private local Ray by
default or an existing cluster with `address`; without Ray, or with backend "local", a spawned
process pool runs the same cell function. Inside a cell everything runs in one process (one
worker for collection and evaluation, one BLAS thread), so the cells are the unit of
parallelism and the results do not depend on the backend.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import closing
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from learners.policies.core import CONTACT_FILTER_ABLATION, GP_POLICIES
from learners.reporting.figures import config_label
from learners.runtime.process_pool import SpawnPool, WorkerDied, worker_count
from learners.runtime.versions import software_versions
from peg_env.atomic_io import write_text_atomic
from peg_env.config import (
    ConfigError,
    PegInHoleConfig,
    at_cad_geometry,
    build_config,
    load_yaml,
    resolve_config_path,
)

SCHEMA_VERSION = 1
SPEC_KEYS = ("name", "config", "set", "grid", "policies", "baselines", "evaluate", "results")
GRID_KEYS = ("preset", "set", "train", "probes", "seed")
MATCHED = "matched"  # grid.train: the model is trained on the cell's own config
CAD = "@cad"  # grid.train suffix: that preset's config at the cell's CAD geometry
EVALUATE_KEYS = ("protocol", "episodes", "seed")
MIN_TRAIN_PROBES = 20  # learners.models.train refuses fewer than 20 contact probes
DEFAULT_EVAL_SEED = 1000
MAX_RETRIES = 3  # local backend: restarts of a pool whose worker process died
BACKENDS = ("ray", "local")
# Policies fitted by pih fit-filter, and every policy that reads a model (the GP ones: pih
# train); the others need none and run as baselines.
FILTER_POLICIES = tuple(CONTACT_FILTER_ABLATION)
MODEL_POLICIES = (*GP_POLICIES, *FILTER_POLICIES)


class SweepSpecError(ValueError):
    """A spec that cannot run; the message is one line naming the spec and the key."""


class SweepError(RuntimeError):
    """A sweep that failed while running (a cell raised, workers kept dying, no backend)."""


# -- the spec ------------------------------------------------------------------------------

@dataclass(frozen=True)
class SweepSpec:
    """A validated spec (see the module docstring for the YAML)."""

    name: str
    policies: tuple[str, ...]
    probes: tuple[int, ...]
    seeds: tuple[int, ...] = (0,)
    presets: tuple[str | None, ...] = (None,)
    grid_set: dict[str, tuple[Any, ...]] = field(default_factory=dict)
    trains: tuple[str | None, ...] = (MATCHED,)  # what each model is trained on (see expand)
    baselines: tuple[str, ...] = ()  # model-free policies, once per config
    config: str | None = None
    set: dict[str, Any] = field(default_factory=dict)
    protocol: str = "known-location"
    episodes: int = 80  # per policy and cell (default: the protocol's count)
    eval_seed: int = DEFAULT_EVAL_SEED
    results: str | None = None
    source: str = "spec"

    def to_dict(self) -> dict[str, Any]:
        """The spec as it determines the cells (output folders left out)."""
        grid: dict[str, Any] = {"preset": list(self.presets),
                                "set": {k: list(v) for k, v in self.grid_set.items()}}
        if self.trains != (MATCHED,):  # (specs without grid.train keep their old record)
            grid["train"] = list(self.trains)
        grid.update(probes=list(self.probes), seed=list(self.seeds))
        out = {"name": self.name, "config": self.config, "set": dict(self.set), "grid": grid,
               "policies": list(self.policies)}
        if self.baselines:
            out["baselines"] = list(self.baselines)
        return {**out,
                "evaluate": {"protocol": self.protocol, "episodes": self.episodes,
                             "seed": self.eval_seed}}


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a spec file; `SweepSpecError` (one line) on any problem."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SweepSpecError(f"{path}: no such sweep spec") from None
    except OSError as exc:
        raise SweepSpecError(f"{path}: cannot read it ({exc.strerror})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SweepSpecError(f"{path}: not valid YAML: {_one_line(exc)}") from None
    return parse_spec(data, str(path))


def _one_line(exc: object) -> str:
    return " ".join(str(exc).split())


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def parse_spec(data: Any, source: str = "spec") -> SweepSpec:
    """Validate a spec mapping (as loaded from YAML) and build every cell's config once, so
    a spec that would fail in its last cell fails before the first one runs."""
    from learners.evaluation.evaluate import PROTOCOLS, ProtocolConfig
    from learners.policies.core import POLICY_NAMES

    def fail(message: str) -> SweepSpecError:
        return SweepSpecError(f"{source}: {message}")

    def mapping(value: Any, where: str, keys: Sequence[str] | None) -> dict[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise fail(f"{where} must be a mapping, got {type(value).__name__}")
        unknown = [k for k in value if keys is not None and k not in keys]
        if unknown:
            raise fail(f"unknown key {where + '.' if where != 'spec' else ''}{unknown[0]}; "
                       f"expected one of {list(keys or ())}")
        return value

    def axis(value: Any, where: str, default: list[Any] | None = None) -> list[Any]:
        if value is None and default is not None:
            return default
        if not isinstance(value, list):
            raise fail(f"{where} must be a list, got {value!r}")
        if not value:
            raise fail(f"{where} is empty; list at least one value")
        for item in value:
            if value.count(item) > 1:
                raise fail(f"{where} lists {item!r} twice")
        return value

    top = mapping(data, "spec", SPEC_KEYS)
    if not top:
        raise fail("empty spec; expected the keys " + ", ".join(SPEC_KEYS))
    name = top.get("name")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", name):
        raise fail(f"name must be a word of letters, digits, '.', '_' or '-', got {name!r}")
    config = top.get("config")
    if config is not None and not isinstance(config, str):
        raise fail(f"config must be a preset name, a YAML path or null, got {config!r}")
    if config is not None:
        _check_config_file(config, "config", fail)
    overrides = mapping(top.get("set"), "set", None)
    grid = mapping(top.get("grid"), "grid", GRID_KEYS)
    if not grid:
        raise fail("grid is empty; give at least grid.probes (the training-set sizes)")
    probes = axis(grid.get("probes"), "grid.probes")
    for n in probes:
        if not _is_int(n) or n < MIN_TRAIN_PROBES:
            raise fail(f"grid.probes: {n!r} is not an integer >= {MIN_TRAIN_PROBES} (training "
                       f"needs {MIN_TRAIN_PROBES} contact probes)")
    seeds = axis(grid.get("seed"), "grid.seed", [0])
    for s in seeds:
        if not _is_int(s) or s < 0:
            raise fail(f"grid.seed: {s!r} is not an integer >= 0")
    presets = axis(grid.get("preset"), "grid.preset", [None])
    for p in presets:
        if p is not None and not isinstance(p, str):
            raise fail(f"grid.preset: {p!r} is not a preset name, a YAML path or null")
        if p is not None:
            _check_config_file(p, "grid.preset", fail)
    grid_set = {}
    for key, values in mapping(grid.get("set"), "grid.set", None).items():
        grid_set[str(key)] = tuple(axis(values, f"grid.set.{key}"))
    trains = axis(grid.get("train"), "grid.train", [MATCHED])
    for t in trains:
        if t is not None and not isinstance(t, str):
            raise fail(f"grid.train: {t!r} is not {MATCHED!r}, a preset name, a YAML path or "
                       "null (the base config)")
        if t not in (None, MATCHED):
            _check_config_file(t.removesuffix(CAD), "grid.train", fail)
    policies = axis(top.get("policies"), "policies")
    baselines = axis(top.get("baselines"), "baselines", [])
    for policy in [*policies, *baselines]:
        if policy not in POLICY_NAMES:
            raise fail(f"unknown policy {policy!r}; expected some of {list(POLICY_NAMES)}")
    if any(p in FILTER_POLICIES for p in policies) and \
            not all(p in FILTER_POLICIES for p in policies):
        raise fail("policies: the contact filter trains its own model (pih fit-filter); list "
                   "its policies in a spec of their own")
    for policy in baselines:
        if policy in MODEL_POLICIES:
            raise fail(f"baselines: {policy!r} needs a trained model; list it under policies")
    evaluate = mapping(top.get("evaluate"), "evaluate", EVALUATE_KEYS)
    protocol = evaluate.get("protocol", "known-location")
    if protocol not in PROTOCOLS:
        raise fail(f"evaluate.protocol {protocol!r} is unknown; expected one of "
                   f"{list(PROTOCOLS)}")
    episodes = evaluate.get("episodes", ProtocolConfig().default_episodes(protocol))
    if not _is_int(episodes) or episodes < 1:
        raise fail(f"evaluate.episodes must be an integer >= 1, got {episodes!r}")
    eval_seed = evaluate.get("seed", DEFAULT_EVAL_SEED)
    if not _is_int(eval_seed) or eval_seed < 0:
        raise fail(f"evaluate.seed must be an integer >= 0, got {eval_seed!r}")
    results = top.get("results")
    if results is not None and not isinstance(results, str):
        raise fail(f"results must be a folder path or null, got {results!r}")
    spec = SweepSpec(name=name, policies=tuple(policies), probes=tuple(probes),
                     seeds=tuple(seeds), presets=tuple(presets), grid_set=grid_set,
                     trains=tuple(trains), baselines=tuple(baselines), config=config,
                     set={str(k): v for k, v in overrides.items()},
                     protocol=protocol, episodes=episodes, eval_seed=eval_seed,
                     results=results, source=source)
    expand(spec)  # every cell's config, checked now
    return spec


def _check_config_file(name: str, where: str, fail: Callable[[str], SweepSpecError]) -> None:
    try:
        load_yaml(resolve_config_path(name))
    except ConfigError as exc:
        raise fail(f"{where}: {_one_line(exc)}") from None


# -- cells ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Training:
    """One collect → train stage: a dataset and its GP models under `<out>/cells/<folder>/`,
    shared by every cell whose model it is (content-addressed: same config, size and seed,
    same folder)."""

    config: dict[str, Any]  # the resolved config the probes are collected under
    config_hash: str
    seed: int
    probes: int
    folder: str  # <config_hash>-seed<S>-n<N>-<plan>, + "-filter" for a contact filter
    kind: str = "gp"  # "gp": collect + pih train; "contact-filter": pih fit-filter

    @property
    def model_file(self) -> str:
        """The model's file, named by the GP recipe or the contact filter's fit version: the
        probes stay valid when the recipe changes, the model and the evaluations that used it
        do not."""
        from learners.models.train import recipe_digest

        if self.kind == "contact-filter":
            from learners.policies.contact_filter.measurement import FIT_VERSION

            return f"model-fit{FIT_VERSION}.json"
        return f"model-{recipe_digest()}.npz"


@dataclass(frozen=True)
class Cell:
    """One evaluation: `policies` on one config, with the model of `training` (None: the
    model-free baselines); plain data, sent to a worker as it is."""

    preset: str | None
    set: tuple[tuple[str, Any], ...]  # this cell's grid.set values, in the spec's key order
    train: str | None  # grid.train: "matched", a preset, None = the base config; or "none"
    seed: int | None
    probes: int | None
    config: dict[str, Any]  # the resolved config (PegInHoleConfig.to_dict())
    config_hash: str
    folder: str  # under <out>/cells/ (a matched cell shares its training's folder)
    eval_stem: str  # eval-<fingerprint of config, policies and evaluation settings>
    policies: tuple[str, ...]
    protocol: str
    episodes: int
    eval_seed: int
    training: Training | None

    @property
    def key(self) -> tuple[str, str]:
        """Two cells with one key are one computation (the randomized row's own model and
        its randomized-trained column, say)."""
        return self.folder, self.eval_stem


def _digest(payload: Any, length: int) -> str:
    text = json.dumps(payload, sort_keys=True, default=list)
    return hashlib.sha256(text.encode()).hexdigest()[:length]


def cell_config(spec: SweepSpec, preset: str | None,
                grid_set: Sequence[tuple[str, Any]] = ()) -> PegInHoleConfig:
    """Base config, the grid's preset merged over it section by section, then the spec's
    `set` and the cell's grid.set values (dotted keys, as `--set`)."""
    nested: dict[str, Any] = load_yaml(resolve_config_path(spec.config)) if spec.config else {}
    if preset is not None:
        for section, values in load_yaml(resolve_config_path(preset)).items():
            if isinstance(values, dict) and isinstance(nested.get(section), dict):
                nested[section] = {**nested[section], **values}
            else:
                nested[section] = values
    overrides = {key.replace(".", "__"): value
                 for key, value in [*spec.set.items(), *grid_set]}
    return build_config(nested, **overrides)


def training_config(spec: SweepSpec, train: str | None, grid_set: Sequence[tuple[str, Any]],
                    config: PegInHoleConfig) -> PegInHoleConfig:
    """The config a cell's model is trained under: the cell's own (`matched`), a preset's or
    the base config's (None), or with the `@cad` suffix that preset's at the cell's CAD
    geometry and on its robot (`peg_env.config.at_cad_geometry`: what the robot knows of the
    part and of itself, not the errors it must face)."""
    if train == MATCHED:
        return config
    if train is not None and train.endswith(CAD):
        return at_cad_geometry(cell_config(spec, train.removesuffix(CAD), grid_set), config)
    return cell_config(spec, train, grid_set)


def expand(spec: SweepSpec) -> list[Cell]:
    """Every cell of the grid, in grid order (preset, set values, train, probes, seed), then
    per config the baselines' cell. A cell's model is trained under the config `grid.train`
    names ("matched": the cell's own; a preset or null: that preset's config, or the base
    config, with the spec's `set` and the cell's grid.set values)."""
    from learners.data.collect import uniform_plan
    from learners.evaluation.evaluate import ProtocolConfig

    protocols = ProtocolConfig()
    episodes = spec.episodes
    keys = list(spec.grid_set)
    try:
        cell_config(spec, None)
    except ConfigError as exc:
        raise SweepSpecError(f"{spec.source}: {'set' if spec.set else 'config'}: "
                             f"{_one_line(exc)}") from None

    def stem(config_dict: dict[str, Any], policies: tuple[str, ...],
             training: Training | None = None) -> str:
        model = {} if training is None else {
            "model": training.model_file}  # a new GP recipe or filter fit: a new evaluation
        return "eval-" + _digest(
            {"config": config_dict, "policies": policies, "protocol": spec.protocol,
             "episodes": episodes, "seed": spec.eval_seed, "protocols": asdict(protocols),
             **model}, 12)

    kind = "contact-filter" if spec.policies[0] in FILTER_POLICIES else "gp"
    cells = []
    for preset in spec.presets:
        for values in itertools.product(*(spec.grid_set[k] for k in keys)):
            grid_set = tuple(zip(keys, values, strict=True))
            label = "grid " + ", ".join([*([f"preset={preset}"] if preset else []),
                                         *(f"{k}={v!r}" for k, v in grid_set)])
            try:
                config = cell_config(spec, preset, grid_set)
            except ConfigError as exc:
                raise SweepSpecError(f"{spec.source}: {label}: {_one_line(exc)}") from None
            config_dict, config_hash = config.to_dict(), config.config_hash()
            for train in spec.trains:
                train_config = training_config(spec, train, grid_set, config)
                for probes in spec.probes:
                    for seed in spec.seeds:
                        plan = uniform_plan(train_config, probes, seed)
                        training = Training(
                            train_config.to_dict(), train_config.config_hash(), seed, probes,
                            f"{train_config.config_hash()}-seed{seed}-n{probes}-"
                            f"{plan.fingerprint()[:8]}" + ("-filter" if kind != "gp" else ""),
                            kind)
                        folder = (training.folder if train_config.to_dict() == config_dict
                                  else f"{config_hash}-on-{training.folder}")
                        cells.append(Cell(preset, grid_set, train, seed, probes, config_dict,
                                          config_hash, folder,
                                          stem(config_dict, spec.policies, training),
                                          spec.policies,
                                          spec.protocol, episodes, spec.eval_seed, training))
            if spec.baselines:
                cells.append(Cell(preset, grid_set, "none", None, None, config_dict,
                                  config_hash, f"{config_hash}-baselines",
                                  stem(config_dict, spec.baselines), spec.baselines,
                                  spec.protocol, episodes, spec.eval_seed, None))
    return cells


def run_training(training: Training, root: str,
                 progress: Callable[[str, int, int], None] | None = None) -> dict[str, Any]:
    """Collect and train one training stage under `<root>/cells/<folder>` unless its model is
    there (resuming a partial collection); returns the wall time of each stage run and the
    stages reused. `progress(stage, done, total)` hears the collection's probes."""
    from learners.data.collect import collect_once, discard_partial, uniform_plan
    from learners.models.train import save_trained, train_model

    folder = Path(root) / "cells" / training.folder
    data_path, model_path = folder / "collect.npz", folder / training.model_file
    timing: dict[str, Any] = {"reused": []}
    if model_path.exists():
        timing["reused"] += ["collect", "train"]
        return timing
    config = build_config(training.config)
    if training.kind == "contact-filter":  # its own short episodes of probes, then the fit
        from learners.policies.contact_filter import fit_filter

        start = time.perf_counter()
        model, _ = fit_filter(config, training.probes, training.seed)
        folder.mkdir(parents=True, exist_ok=True)
        model.save(model_path)  # written last: its presence means the stage is done
        timing["train_s"] = time.perf_counter() - start
        return timing
    start = time.perf_counter()
    parts = data_path.with_name(data_path.name + ".parts")
    if parts.exists() and not (parts / "plan.json").exists():
        discard_partial(data_path)  # killed between creating the folder and its plan
    if data_path.exists():
        timing["reused"].append("collect")
    dataset = collect_once(uniform_plan(config, training.probes, training.seed), data_path,
                           workers=1, resume=True,
                           progress=progress and (
                               lambda done, total: progress("collect", done, total)))
    timing["collect_s"] = time.perf_counter() - start
    start = time.perf_counter()
    model, metrics = train_model(dataset, seed=training.seed)
    save_trained(model, metrics, dataset, model_path)
    timing["train_s"] = time.perf_counter() - start
    return timing


def run_evaluation(cell: Cell, root: str,
                   progress: Callable[[str, int, int], None] | None = None) -> dict[str, Any]:
    """Evaluate one cell's policies into `<root>/cells/<folder>/<eval_stem>.json` unless it is
    there; its training must have run. A model used under another config than it was trained
    on is loaded with `force` on purpose: how it holds up there is what such a cell measures.
    """
    from learners.evaluation.evaluate import evaluate_policies

    folder = Path(root) / "cells" / cell.folder
    if (folder / f"{cell.eval_stem}.json").exists():
        return {"reused": ["evaluate"]}
    model_path = None if cell.training is None else (
        Path(root) / "cells" / cell.training.folder / cell.training.model_file)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*loading anyway.*")
        evaluate_policies(build_config(cell.config), cell.policies, cell.protocol,
                          cell.episodes, cell.eval_seed, model_path=model_path,
                          force=cell.training is not None
                          and cell.training.config != cell.config,
                          workers=1, results=folder, stem=cell.eval_stem,
                          header=f"Sweep cell {cell.folder}\n\n",
                          progress=progress and (lambda name, done, total: progress(
                              f"evaluate {name}", done, total)))
    return {"reused": [], "evaluate_s": time.perf_counter() - start}


def run_stage(kind: str, item: Training | Cell, root: str) -> dict[str, Any]:
    """One stage as a Ray task or pool job: "train" a `Training`, "evaluate" a `Cell`."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):  # stages are the parallelism: one BLAS thread each
        if kind == "train":
            assert isinstance(item, Training)
            return run_training(item, root)
        assert isinstance(item, Cell)
        return run_evaluation(item, root)


def cell_outcome(cell: Cell, root: Path) -> dict[str, Any] | None:
    """A finished cell's summaries and its model's held-out metrics (None for baselines),
    read from its files (None: not finished). The aggregate is built from these only."""
    from learners.models.gp import MisalignmentModel

    eval_path = root / "cells" / cell.folder / f"{cell.eval_stem}.json"
    model_path = None if cell.training is None else (
        root / "cells" / cell.training.folder / cell.training.model_file)
    if not eval_path.exists() or (model_path is not None and not model_path.exists()):
        return None
    summaries = json.loads(eval_path.read_text(encoding="utf-8"))["summaries"]
    if model_path is None or model_path.suffix != ".npz":
        return {"summaries": summaries, "held_out": None}
    metrics = MisalignmentModel.read_metadata(model_path)["held_out_metrics"]
    return {"summaries": summaries,
            "held_out": {k: v for k, v in metrics.items() if k != "fit_time_s"}}


# -- running the cells ---------------------------------------------------------------------

def _ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


Job = tuple[str, Any, str]  # ("train" | "evaluate", Training | Cell, root)


def _run_on_ray(jobs: list[Job], workers: int | None, address: str | None
                ) -> Iterator[tuple[int, dict[str, Any]]]:
    from learners.runtime import ray_backend

    try:
        with ray_backend.session(workers, address) as limit:
            tasks = ray_backend.map_unordered(run_stage, jobs, limit)
            with closing(tasks):  # cancel what is in flight before the session ends
                yield from tasks
    except ray_backend.TaskFailed as exc:
        raise SweepError(f"{_job_name(jobs[exc.index])} failed: {exc}") from None
    except ray_backend.BackendError as exc:
        raise SweepError(str(exc)) from None


def _run_local(jobs: list[Job], workers: int | None) -> Iterator[tuple[int, dict[str, Any]]]:
    """The stages in the spawned process pool; a pool whose worker died (SIGKILL, OOM) is
    restarted on the unfinished stages, which resume from disk, up to MAX_RETRIES times."""
    try:
        with SpawnPool(worker_count(workers, len(jobs)), max_restarts=MAX_RETRIES) as pool:
            yield from pool.map_unordered(_run_stage_job, jobs)
    except WorkerDied as exc:
        raise SweepError(f"{exc}; the finished stages are kept, rerun to resume") from None


def _job_name(job: Job) -> str:
    kind, item, _ = job
    return f"{'training' if kind == 'train' else 'cell'} {item.folder}"


def _run_stage_job(job: Job) -> dict[str, Any]:
    try:
        return run_stage(*job)
    except Exception as exc:  # one line naming the stage, raised in the parent
        raise SweepError(f"{_job_name(job)} failed: {type(exc).__name__}: "
                         f"{_one_line(exc)}") from None


def _stage_printer(name: str) -> None:
    print(name)


@dataclass
class SweepRun:
    """What `run_sweep` produced: the aggregate and the files written."""

    aggregate: dict[str, Any]
    files: list[Path]
    root: Path | None = None  # the work folder (the stages' files)


def run_sweep(spec: SweepSpec, out: str | Path | None = None, *, results: str | Path | None = None,
              workers: int | None = None, backend: str | None = None,
              address: str | None = None,
              stage: Callable[[str], Callable[[int, int], None] | None] = _stage_printer,
              log: Callable[[str], None] = print, command: str = "") -> SweepRun:
    """Run every unfinished stage of `spec` under `out` (default runs/sweeps/<name>) and write
    the aggregate there and, if `results` (default: the spec's), into that folder.

    The trainings the unfinished cells need run first, then the cells' evaluations, each
    phase spread over the workers. `backend`: "ray" (default when Ray is installed) or
    "local"; `address`: an existing Ray cluster ("auto", "host:port"); `workers`: stages at
    once (default: every core, or every CPU of the cluster). `stage(name)` is called once per
    phase and returns a `progress(done, total)` (or None); `log` gets the one-line notes.
    Raises `SweepError` if a stage fails.
    """
    if backend is not None and backend not in BACKENDS:
        raise SweepError(f"unknown backend {backend!r}; expected one of {list(BACKENDS)}")
    if backend is None:
        backend = "ray" if _ray_available() else "local"
        if backend == "local":
            log("Ray is not installed (pip install -e \".[ray]\"): running the cells in local "
                "processes")
    elif backend == "ray" and not _ray_available():
        raise SweepError("backend ray needs Ray: pip install -e \".[ray]\"")
    if address is not None and backend != "ray":
        raise SweepError("an address (an existing Ray cluster) needs the ray backend")
    root = Path(out if out is not None else Path("runs") / "sweeps" / spec.name).resolve()
    target = results if results is not None else spec.results
    for folder in (root, target):
        if folder is not None and Path(folder).exists() and not Path(folder).is_dir():
            raise SweepError(f"{folder} is a file, not a folder")
    cells = expand(spec)
    start = time.perf_counter()
    outcomes = {cell.key: cell_outcome(cell, root) for cell in cells}
    todo = list({cell.key: cell for cell in cells if outcomes[cell.key] is None}.values())
    trainings = list({c.training.folder: c.training for c in todo if c.training is not None
                      and not (root / "cells" / c.training.folder / c.training.model_file
                               ).exists()}.values())
    trainings.sort(key=lambda t: -t.probes)  # largest first: a shorter tail
    where = f"Ray at {address}" if address else ("local Ray" if backend == "ray" else
                                                 "local processes")
    n_unique = len({cell.key for cell in cells})
    timings: dict[str, Any] = {}

    def run_phase(kind: str, items: list[Any], title: str) -> Iterator[tuple[Any, Any]]:
        progress = stage(title)
        if progress:
            progress(0, len(items))
        if not items:
            return
        jobs: list[Job] = [(kind, item, str(root)) for item in items]
        run = (_run_on_ray(jobs, workers, address) if backend == "ray"
               else _run_local(jobs, workers))
        for done, (index, timing) in enumerate(run, start=1):
            if progress:
                progress(done, len(items))
            yield items[index], timing

    if trainings:
        for training, timing in run_phase(
                "train", trainings, f"sweep {spec.name}: {len(trainings)} trainings to run "
                                    f"on {where}"):
            timings[training.folder] = timing
    for cell, timing in run_phase(
            "evaluate", todo, f"sweep {spec.name}: {n_unique} cells, {n_unique - len(todo)} "
                              f"finished before, {len(todo)} to run on {where}"):
        timings[f"{cell.folder}/{cell.eval_stem}"] = timing
        outcomes[cell.key] = cell_outcome(cell, root)
    agg = aggregate(spec, cells, outcomes)
    agg["versions"] = software_versions()
    agg["run"] = {"backend": backend, "address": address, "workers": workers,
                  "wall_s": time.perf_counter() - start, "cells_run": len(todo),
                  "cells": timings}
    files = write_outputs(agg, root, Path(target) if target is not None else None, command)
    return SweepRun(agg, files, root)


# -- the aggregate -------------------------------------------------------------------------

def _wilson(successes: int, trials: int) -> tuple[float, float]:
    from learners.evaluation.evaluate import wilson_interval

    return wilson_interval(successes, trials)


def aggregate(spec: SweepSpec, cells: list[Cell], outcomes: dict[Any, Any]) -> dict[str, Any]:
    """Rows per cell and policy, pooled rows per config, training, size and policy (grid
    order). A row's `train` is the cell's grid.train ("matched" unless the spec trains
    elsewhere; "none" for the baselines, whose seed and train_probes are None)."""
    rows: list[dict[str, Any]] = []
    hashes: list[dict[str, Any]] = []
    cell_info = []
    for cell in cells:
        outcome = outcomes[cell.key]
        entry = {"preset": cell.preset, "set": dict(cell.set), "config_hash": cell.config_hash}
        if entry not in hashes:
            hashes.append(entry)
        by_policy = {s["policy"]: s for s in outcome["summaries"]}
        for policy in cell.policies:
            s = by_policy[policy]
            rows.append({"preset": cell.preset, "set": dict(cell.set), "train": cell.train,
                         "seed": cell.seed, "train_probes": cell.probes, "policy": policy,
                         "episodes": s["episodes"], "successes": s["successes"],
                         "success_rate": s["success_rate"], "wilson_low": s["wilson95"][0],
                         "wilson_high": s["wilson95"][1],
                         "mean_probes_success": s["probes_per_success"]["mean"],
                         "mean_time_success_s": s["time_to_insertion_s"]["mean"],
                         "config_hash": cell.config_hash})
        cell_info.append({"folder": cell.folder, "preset": cell.preset, "set": dict(cell.set),
                          "train": cell.train, "seed": cell.seed, "train_probes": cell.probes,
                          "held_out": outcome["held_out"],
                          **({} if cell.training is None else
                             {"training": cell.training.folder})})
    return {"schema_version": SCHEMA_VERSION, "spec": spec.to_dict(), "config_hashes": hashes,
            "rows": rows, "pooled": pool_seeds(rows), "cells": cell_info}


def pool_seeds(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Seeds pooled per (preset, set, train_probes, policy): successes and episodes summed,
    the Wilson interval of the pooled rate, probes and time per insertion averaged over all
    successes, and the range of the per-seed success rates and mean probes."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        key = json.dumps([row["preset"], row["set"], row.get("train"), row["train_probes"],
                          row["policy"]], sort_keys=True)
        groups.setdefault(key, []).append(row)
    pooled = []
    for group in groups.values():
        first = group[0]
        episodes = sum(r["episodes"] for r in group)
        successes = sum(r["successes"] for r in group)
        low, high = _wilson(successes, episodes)
        probes = [r["mean_probes_success"] for r in group if r["successes"]]
        pooled.append({
            "preset": first["preset"], "set": first["set"], "train": first.get("train"),
            "train_probes": first["train_probes"], "policy": first["policy"],
            "seeds": [r["seed"] for r in group], "episodes": episodes,
            "successes": successes, "success_rate": successes / episodes,
            "wilson_low": low, "wilson_high": high,
            "mean_probes_success": _weighted(group, "mean_probes_success"),
            "mean_time_success_s": _weighted(group, "mean_time_success_s"),
            "success_rate_range": [min(r["success_rate"] for r in group),
                                   max(r["success_rate"] for r in group)],
            "mean_probes_success_range": [min(probes), max(probes)] if probes else None,
            "config_hash": first["config_hash"]})
    return pooled


def _weighted(group: list[dict[str, Any]], key: str) -> float | None:
    """Mean over every success of the group, from per-seed means weighted by successes."""
    successes = sum(r["successes"] for r in group)
    if not successes:
        return None
    return sum(r[key] * r["successes"] for r in group if r["successes"]) / successes


def _fmt(value: float | None, spec: str) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) \
        else format(value, spec)


def pooled_table(agg: dict[str, Any]) -> str:
    """The pooled results as a Markdown table, one line per config, training size and
    policy (what `pih sweep` prints)."""
    pooled = agg["pooled"]
    several = len({config_label(r["preset"], r["set"]) for r in pooled}) > 1
    per_seed: dict[tuple[str, int, str], list[str]] = {}
    trains = len({r.get("train") for r in pooled}) > 1

    def label_of(r: dict[str, Any]) -> str:
        return config_label(r["preset"], r["set"]) + (
            f", trained on {r['train']}" if trains and r.get("train") not in (None, "none")
            else "")

    several = several or trains
    for row in agg["rows"]:
        key = (label_of(row), row["train_probes"], row["policy"])
        per_seed.setdefault(key, []).append(f"{row['successes']}")
    lines = ["| " + ("config | " if several else "") + "training probes | policy | success "
             "(seeds pooled) | Wilson 95 % | per seed | probes per insertion | time to "
             "insertion s |",
             "|" + "---|" * (7 + several)]
    for r in pooled:
        label = label_of(r)
        spread = r["mean_probes_success_range"]
        probes = _fmt(r["mean_probes_success"], ".2f") + (
            f" ({spread[0]:.2f}–{spread[1]:.2f})" if spread else "")
        seeds = ", ".join(per_seed[(label, r["train_probes"], r["policy"])])
        lines.append("| " + (f"{label} | " if several else "") +
                     f"{_fmt(r['train_probes'], 'd')} | {r['policy']} | "
                     f"{r['successes']}/{r['episodes']} "
                     f"| [{r['wilson_low']:.2f}, {r['wilson_high']:.2f}] | {seeds} | {probes} "
                     f"| {_fmt(r['mean_time_success_s'], '.2f')} |")
    return "\n".join(lines) + "\n"


def markdown_report(agg: dict[str, Any], command: str = "") -> str:
    """What the sweep ran, the pooled table and the config hashes."""
    spec = agg["spec"]
    grid, ev = spec["grid"], spec["evaluate"]
    base = spec["config"] or "the paper's defaults"
    overrides = ", ".join(f"{k}={v}" for k, v in spec["set"].items()) or "none"
    lines = [f"# Sweep: {spec['name']}", "",
             *([f"Command: `{command}`", ""] if command else []),
             f"{len(agg['cells'])} cells (presets × set values × training sizes "
             f"{grid['probes']} × seeds {grid['seed']}), config {base}, overrides {overrides}. "
             f"Each cell collects its probes, trains the GP models and runs {ev['episodes']} "
             f"{ev['protocol']} episodes (seed {ev['seed']}, the same episodes in every cell) "
             "per policy. Successes are pooled over seeds, with the Wilson 95 % interval of "
             "the pooled rate; per seed: successes of each seed; probes per insertion: mean "
             "over all successes (range of the per-seed means).", "",
             pooled_table(agg),
             "Config hashes: " + "; ".join(
                 f"{config_label(h['preset'], h['set'])}: `{h['config_hash']}`"
                 for h in agg["config_hashes"]) + ". Held-out metrics per cell are in the JSON."]
    return "\n".join(lines) + "\n"


def write_outputs(agg: dict[str, Any], root: Path, results: Path | None,
                  command: str = "") -> list[Path]:
    """aggregate.json/.md (+ figure) under `root`, and copies named after the spec in
    `results` (whose README is then re-rendered, as every study command does)."""
    from learners.reporting import figures

    text = json.dumps(agg, indent=1, default=float) + "\n"
    report = markdown_report(agg, command)
    draw = len(agg["spec"]["grid"]["probes"]) > 1
    files = [write_text_atomic(root / "aggregate.json", text),
             write_text_atomic(root / "aggregate.md", report)]
    if draw:
        files.append(figures.plot_sweep(agg["pooled"], root / "fig_aggregate.png",
                                        agg["spec"]["name"]))
    if results is not None:
        stem = agg["spec"]["name"].replace("-", "_")
        files += [write_text_atomic(results / f"{stem}.json", text),
                  write_text_atomic(results / f"{stem.upper()}.md", report)]
        if draw:
            files.append(figures.plot_sweep(agg["pooled"], results / f"fig_{stem}.png",
                                            agg["spec"]["name"]))
        from learners.reporting.results_readme import write_results_readme

        write_results_readme(results)
    return files


def comparable(agg: dict[str, Any]) -> dict[str, Any]:
    """The aggregate without its `run` record (backend, wall times): what two runs of one
    spec must agree on, however they were run or interrupted."""
    return {k: v for k, v in agg.items() if k != "run"}
