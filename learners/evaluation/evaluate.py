"""`pih evaluate`: run policies under the paper's protocols and summarise honestly.

Protocols (paper, "Performance of the ML-based Controller", Table II):
- `known-location`: hole at its nominal position, estimation error U[-R, R]^2
  (paper: 80 trials; LfD+SL 79/80, LfD 0/80).
- `moving-hole`: hole positions drawn uniformly in a 12 cm × 10 cm region, the estimate from a
  camera error model biased in one direction plus Gaussian noise (paper: 50 trials; 48/50 vs
  0/50). Bias and noise are `ProtocolConfig` fields; `configs/protocols.yaml` documents the
  defaults and an edited copy can be passed with `pih evaluate --protocols`.

Reported per policy: success with a Wilson 95 % interval, probes per success, simulated time to
insertion (from the end of the approach), peak contact force, and failures by reason.

`evaluate_policies` is the one evaluate-summarise-write loop (`pih evaluate`, `pih reproduce`).
Every episode is a `reset(seed, options)` from a plan drawn up front, so with `workers=N` the plan
is sharded over N spawned processes, each with its own env and policy, and the records are the
same for any N. A policy that learns across episodes (`learns_across_episodes`, the calibrated
contact filter) runs its plan in order in this process instead, and an interrupted run of it
starts its episodes again, since each depends on the ones before. With `minari_dataset` the
transitions are also written as a Minari dataset.
"""

from __future__ import annotations

import json
import math
import warnings
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

from learners.runtime.process_pool import SpawnPool, worker_count
from learners.runtime.versions import package_version, software_versions
from peg_env.atomic_io import write_text_atomic
from peg_env.config import PegInHoleConfig, build_config
from peg_env.env import PegInHoleEnv

PROTOCOLS = ("known-location", "moving-hole")
ENV_ID = "PegInHole-v0"  # as registered by `import peg_env`
MAX_SHARD = 25  # episodes per task sent to a worker (progress granularity, load balance)


class EvaluationError(ValueError):
    """Input an evaluation cannot run with (policy, protocol, model, results folder, Minari
    dataset id); raised before any episode runs."""


@dataclass(frozen=True)
class ProtocolConfig:
    """Error models of the two protocols (SI units)."""

    known_location_episodes: int = 80  # count, paper: 80 trials
    moving_hole_episodes: int = 50  # count, paper: 50 hole positions
    region_x_m: float = 0.12  # m, width of the region the hole is moved in (paper: 12 cm)
    region_y_m: float = 0.10  # m, depth of that region (paper: 10 cm)
    camera_bias_m: tuple[float, float] = (0.004, -0.003)  # m, systematic camera error x, y
    camera_noise_std_m: float = 0.0015  # m, random camera error per axis (Gaussian)

    @classmethod
    def from_yaml(cls, path: str | Path) -> ProtocolConfig:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
        if not isinstance(data, dict):
            raise ValueError(f"{path}: expected a mapping of protocol keys, got "
                             f"{type(data).__name__}")
        unknown = set(data) - {f for f in cls.__dataclass_fields__}
        if unknown:
            raise ValueError(f"{path}: unknown protocol keys {sorted(unknown)}")
        if "camera_bias_m" in data:
            data["camera_bias_m"] = tuple(float(v) for v in data["camera_bias_m"])
        return cls(**data)

    def default_episodes(self, protocol: str) -> int:
        """The protocol's episode count (the paper's 80 or 50 unless edited)."""
        _check_protocol(protocol)
        return (self.known_location_episodes if protocol == "known-location"
                else self.moving_hole_episodes)


def _check_protocol(protocol: str) -> None:
    if protocol not in PROTOCOLS:
        raise EvaluationError(f"unknown protocol {protocol!r}; expected one of {PROTOCOLS}")


@dataclass
class EpisodeRecord:
    """What happened in one episode; times in s, forces in N, positions in m."""

    policy: str
    protocol: str
    episode: int
    seed: int
    success: bool
    probes: int
    time_to_insertion_s: float | None
    episode_time_s: float
    peak_force_n: float
    failure: str | None
    initial_offset_m: list[float] = field(default_factory=list)
    hole_xy_m: list[float] = field(default_factory=list)
    time_split_s: list[float] = field(default_factory=list)  # peg_env.env.TIME_SPLIT order


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (95 % by default)."""
    if trials <= 0:
        raise ValueError("trials must be > 0")
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must lie in [0, {trials}], got {successes}")
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def protocol_episodes(protocol: str, n: int, seed: int,
                      config: ProtocolConfig) -> list[tuple[int, dict[str, Any]]]:
    """(reset seed, reset options) per episode; the same list for every policy."""
    _check_protocol(protocol)
    rng = np.random.default_rng(seed)
    seeds = rng.integers(0, 2**31 - 1, size=n)
    episodes = []
    for i in range(n):
        if protocol == "known-location":
            episodes.append((int(seeds[i]), {}))  # the env draws U[-R, R]^2 from the seed
        else:
            hole = rng.uniform([-config.region_x_m / 2, -config.region_y_m / 2],
                               [config.region_x_m / 2, config.region_y_m / 2])
            error = np.array(config.camera_bias_m) + rng.normal(0, config.camera_noise_std_m, 2)
            episodes.append((int(seeds[i]), {"hole_xy": hole, "offset": error}))
    return episodes


def run_episode(env: PegInHoleEnv, policy: Any, protocol: str, episode: int, seed: int,
                options: dict[str, Any]) -> EpisodeRecord:
    """One episode: the policy's own loop if it has one (spiral search), else act/step."""
    obs, info = env.reset(seed=seed, options=options or None)
    initial = [float(v) for v in info["offset"]]
    approach_time = info["approach_time"]
    if hasattr(policy, "run_episode"):
        info = policy.run_episode(env, obs, info)
    else:
        policy.reset()
        done = False
        while not done:
            action = policy.act(obs, info)
            if np.size(action) == 2 and env.action_space.shape == (4,):  # tilt_action
                action = np.concatenate([action, np.zeros(2)])  # level: as without the key
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        if hasattr(policy, "end_episode"):  # a policy that learns across episodes
            policy.end_episode(bool(info["inserted"]))
    elapsed = info["sim_time"] - approach_time
    return EpisodeRecord(
        policy=policy.name, protocol=protocol, episode=episode, seed=seed,
        success=bool(info["inserted"]), probes=int(info["probes"]),
        time_to_insertion_s=elapsed if info["inserted"] else None, episode_time_s=elapsed,
        peak_force_n=float(info["peak_force"]), failure=info["failure"],
        initial_offset_m=initial, hole_xy_m=[float(v) for v in info["hole_xy"]],
        time_split_s=[float(v) for v in info["time_split_s"]])


def evaluate(make_env: Callable[[], PegInHoleEnv], policy: Any, protocol: str, episodes: int,
             seed: int, config: ProtocolConfig | None = None,
             progress: Callable[[int, int], None] | None = None) -> list[EpisodeRecord]:
    """One policy object on one env in this process (`evaluate_policies` is the parallel,
    summarising, file-writing loop over policies by name)."""
    plan = protocol_episodes(protocol, episodes, seed, config or ProtocolConfig())
    env = make_env()
    records = []
    for i, (episode_seed, options) in enumerate(plan):
        records.append(run_episode(env, policy, protocol, i, episode_seed, options))
        if progress:
            progress(i + 1, episodes)
    env.close()
    return records


# -- recording transitions (Minari) -------------------------------------------------------

_OPTIONAL_STRINGS = ("failure", "unstable_reason")  # None or absent: ""


def fixed_info(info: Mapping[str, Any]) -> dict[str, Any]:
    """The env's `info` with the same keys, types and shapes at every step, as a Minari dataset
    needs: `failure` (None or a reason) and `unstable_reason` (only after an instability) are
    always there as strings, "" when there is none; None elsewhere also becomes ""; numbers
    become numpy scalars (bool, int64, float64), sequences float64 arrays, dicts recursively."""
    out = {key: _fixed_value(value) for key, value in info.items()}
    out.update({key: "" if info.get(key) is None else str(info[key])
                for key in _OPTIONAL_STRINGS})
    return out


def _fixed_value(value: Any) -> Any:
    if value is None or isinstance(value, str):
        return value or ""
    if isinstance(value, Mapping):
        return {key: _fixed_value(v) for key, v in value.items()}
    if isinstance(value, bool | np.bool_):
        return np.bool_(value)
    if isinstance(value, int | np.integer):
        return np.int64(value)
    if isinstance(value, float | np.floating):
        return np.float64(value)
    array = np.asarray(value)
    return array.astype(np.float64) if array.dtype.kind == "f" else array


def _stack_infos(infos: list[dict[str, Any]], prefix: str = "") -> dict[str, Any]:
    """Per key, every step's value stacked (strings: a list), refusing a key, type or shape
    that changes within the episode (Minari could not store it)."""
    out: dict[str, Any] = {}
    for key in infos[0]:
        if any(info.keys() != infos[0].keys() for info in infos):
            changed = sorted(set().union(*infos) - set(infos[0]))
            raise ValueError(f"info keys {changed} appear within an episode; a recorded "
                             "episode needs the same info keys at every step")
        values = [info[key] for info in infos]
        first = values[0]
        if any(type(v) is not type(first) or np.shape(v) != np.shape(first) for v in values):
            raise ValueError(f"info[{prefix}{key!r}] changes type or shape within an episode")
        if isinstance(first, dict):
            out[key] = _stack_infos(values, f"{prefix}{key!r}, ")
        else:
            out[key] = values if isinstance(first, str) else np.stack(values)
    return out


class EpisodeRecorder(gym.Wrapper):
    """Records every episode's transitions: observations and `fixed_info` infos from the reset
    on (steps + 1 rows), actions (as the action space's dtype), rewards, terminations and
    truncations (steps rows). `take_episode()` hands over the last episode as arrays, the
    layout of a Minari episode buffer."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._episode: dict[str, Any] | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._episode = {"seed": seed, "options": options, "observations": [np.array(obs)],
                         "actions": [], "rewards": [], "terminations": [], "truncations": [],
                         "infos": [fixed_info(info)]}
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._episode is None:
            raise RuntimeError("EpisodeRecorder.step() before reset()")
        episode = self._episode
        episode["observations"].append(np.array(obs))
        episode["actions"].append(np.asarray(action, dtype=self.action_space.dtype))
        episode["rewards"].append(float(reward))
        episode["terminations"].append(bool(terminated))
        episode["truncations"].append(bool(truncated))
        episode["infos"].append(fixed_info(info))
        return obs, reward, terminated, truncated, info

    def take_episode(self) -> dict[str, Any]:
        """The last episode as arrays (infos: one array or list of strings per key)."""
        episode, self._episode = self._episode, None
        if episode is None or not episode["actions"]:
            raise RuntimeError("no recorded episode with at least one step")
        episode["infos"] = _stack_infos(episode["infos"])
        for key in ("observations", "actions", "rewards", "terminations", "truncations"):
            episode[key] = np.stack(episode[key]) if key in ("observations", "actions") \
                else np.asarray(episode[key])
        return episode


def write_minari_dataset(dataset_id: str, episodes: Sequence[dict[str, Any]],
                         config: PegInHoleConfig, policy: str, description: str = "") -> Path:
    """Write recorded episodes (`EpisodeRecorder.take_episode`) as a local Minari dataset whose
    `recover_environment()` is `PegInHole-v0` with this config. The root is
    `$MINARI_DATASETS_PATH` or `~/.minari/datasets`; returns the dataset's folder."""
    import minari
    from minari.data_collector import EpisodeBuffer
    from minari.storage import get_dataset_path

    spec = replace(gym.spec(ENV_ID), kwargs={"config": config.to_dict()})
    spaces = PegInHoleEnv(config)
    buffers = [EpisodeBuffer(id=k, seed=e["seed"], options=e["options"] or None,
                             observations=e["observations"], actions=e["actions"],
                             rewards=e["rewards"], terminations=e["terminations"],
                             truncations=e["truncations"], infos=e["infos"])
               for k, e in enumerate(episodes)]
    version = package_version()
    with warnings.catch_warnings():  # a local dataset has no author, e-mail or code permalink
        warnings.filterwarnings("ignore", message=r"`(author|author_email|code_permalink)` is")
        minari.create_dataset_from_buffers(
            dataset_id, buffers, env=spec, eval_env=spec, algorithm_name=policy,
            observation_space=spaces.observation_space, action_space=spaces.action_space,
            description=description or f"pih evaluate: policy {policy}",
            requirements=[f"pih=={version}"] if version != "unknown" else None)
    spaces.close()
    return Path(get_dataset_path(dataset_id))


def _check_minari_target(dataset_id: str, policies: Mapping[str, Any]) -> None:
    try:
        import minari  # noqa: F401
        from minari.dataset.minari_dataset import parse_dataset_id
        from minari.storage import get_dataset_path
    except ImportError as exc:
        raise EvaluationError("recording a Minari dataset needs the minari package: "
                              "pip install 'pih[minari]'") from exc
    if len(policies) != 1:
        raise EvaluationError(f"a Minari dataset records one policy; got {len(policies)} "
                              f"({', '.join(policies)})")
    name, policy = next(iter(policies.items()))
    if hasattr(policy, "run_episode"):
        raise EvaluationError(f"policy {name!r} runs its own episode loop, not env.step "
                              "transitions; a Minari dataset can record step-based policies "
                              "only (reset/act)")
    try:
        parse_dataset_id(dataset_id)
    except (ValueError, TypeError) as exc:
        raise EvaluationError(f"Minari dataset id {dataset_id!r} must look like "
                              "[namespace/]name-vN, e.g. pih/gp-regression-v0") from exc
    if get_dataset_path(dataset_id).exists():
        raise EvaluationError(f"Minari dataset {dataset_id!r} already exists at "
                              f"{get_dataset_path(dataset_id)}; choose another name or version, "
                              f"or delete it (minari delete {dataset_id})")


# -- running episodes, here or in worker processes -----------------------------------------

Plan = list[tuple[int, int, dict[str, Any]]]  # (episode index, reset seed, reset options)


def _run_one(env: Any, policy: Any, protocol: str, index: int, seed: int,
             options: dict[str, Any]) -> tuple[EpisodeRecord, dict[str, Any] | None]:
    record = run_episode(env, policy, protocol, index, seed, options)
    return record, env.take_episode() if isinstance(env, EpisodeRecorder) else None


def _load_model(path: str | Path | None, config: PegInHoleConfig | None = None,
                force: bool = False) -> Any:
    """The model at `path` (None: no model); with `config`, refuse one trained for another
    configuration or under another sensor (`check_training_sensor`)."""
    if path is None:
        return None
    if Path(path).suffix == ".json":  # a contact filter's fitted constants (pih fit-filter)
        from learners.policies.contact_filter import ContactFilterModel

        try:
            return ContactFilterModel.load(path)
        except (OSError, ValueError, KeyError) as exc:
            raise EvaluationError(f"cannot read contact-filter model {path}: {exc}") from exc
    from learners.models.rl_policy import PolicyFileError, is_rl_policy, load_policy

    if is_rl_policy(path):  # a pih train-rl run folder or its policy.npz
        try:
            actor = load_policy(path, config=config, force=force)
        except PolicyFileError as exc:
            raise EvaluationError(str(exc)) from exc
        check_training_sensor(path, actor.config, config, force)
        return actor
    from learners.models.gp import MisalignmentModel, ModelFileError

    try:
        model = MisalignmentModel.load(
            path, expected_config_hash=config.config_hash() if config else None, force=force)
    except ModelFileError as exc:
        raise EvaluationError(str(exc)) from exc
    check_training_sensor(path, getattr(model, "metadata_", {}).get("config"), config, force,
                          reads=_floored_inputs(model))
    return model


def _floored_inputs(model: Any) -> tuple[str, ...] | None:
    """The wrench components a GP fitted with an input floor reads (None: the old scaling)."""
    if getattr(model, "input_floor", None) is None or not hasattr(model, "active_inputs_"):
        return None
    from peg_env.sensor import WRENCH_LABELS

    return tuple(name for name, on in zip(WRENCH_LABELS, model.active_inputs_, strict=True) if on)


def check_training_sensor(path: str | Path, trained: Mapping[str, Any] | None,
                          config: PegInHoleConfig | None, force: bool,
                          reads: tuple[str, ...] | None = None) -> None:
    """Refuse (with `force`: warn about) a model trained under another sensor than `config`'s.

    `config_hash` leaves the sensor out on purpose (the contact physics do not depend on it),
    but a model fitted to one sensor's readings can read another's at chance (a noise-free
    GP with the old input scaling on a real sensor: results/SENSOR_ROBUSTNESS.md). The message
    names each `sensor.` key that differs. A GP fitted with the input floor (`reads`: the
    components it reads) is only warned about: it ignores what no sensor resolves, and is
    measured robust under every sensor preset. A model that did not store its training
    configuration is not checked."""
    if config is None or not isinstance(trained, Mapping) or "sensor" not in trained:
        return
    from learners.models.rl_policy import config_differences

    defaults = PegInHoleConfig().to_dict()["sensor"]  # keys added since the model was trained
    differs = config_differences({"sensor": {**defaults, **trained["sensor"]}},
                                 {"sensor": config.to_dict()["sensor"]}, skip=())
    if not differs:
        return
    if reads is not None:
        warnings.warn(f"{path}: model was trained under another sensor ({'; '.join(differs)}); "
                      f"it reads only {', '.join(reads)}, scaled no finer than a sensor "
                      "resolves (the input floor), which results/SENSOR_ROBUSTNESS.md measures "
                      "robust under every sensor preset", UserWarning, stacklevel=3)
        return
    message = (f"{path}: model was trained under another sensor ({'; '.join(differs)}); "
               "config_hash leaves the sensor out, but a model fitted to one sensor's readings "
               "can read another's at chance: evaluate under the training sensor or pass force")
    if not force:
        raise EvaluationError(message)
    warnings.warn(message + " (force=True: loading anyway)", UserWarning, stacklevel=3)


_WORKER: dict[str, Any] = {}


def _worker_init(config_dict: dict[str, Any], model_path: str | None, record: bool) -> None:
    config = build_config(config_dict)
    env = PegInHoleEnv(config)
    _WORKER.update(env=EpisodeRecorder(env) if record else env, policies={}, config=config,
                   model=_load_model(model_path))  # the parent has checked its config hash


def _worker_run(job: tuple[str, str, Plan]) -> list[tuple[EpisodeRecord, dict[str, Any] | None]]:
    from learners.policies.core import make_policy

    name, protocol, shard = job
    policies = _WORKER["policies"]
    if name not in policies:
        policies[name] = make_policy(name, _WORKER["model"], config=_WORKER["config"])
    return [_run_one(_WORKER["env"], policies[name], protocol, *episode) for episode in shard]


class _Runner:
    """Runs a policy's plan here (one worker) or over the spawned pool, each worker with its
    own env, model and policies; the pool lives for all the policies of one evaluation."""

    def __init__(self, config: PegInHoleConfig, model_path: Path | None, model: Any,
                 record: bool, workers: int) -> None:
        self.config, self.model_path, self.model = config, model_path, model
        self.record, self.workers = record, workers
        self._env: Any = None
        self._pool = SpawnPool(workers, _worker_init, (
            config.to_dict(), None if model_path is None else str(model_path), record))

    def __enter__(self) -> _Runner:
        return self

    def __exit__(self, *exc: object) -> None:
        self._pool.close(cancel=exc[0] is not None)
        if self._env is not None:
            self._env.close()

    def run(self, name: str, protocol: str, plan: Plan, policy: Any,
            progress: Callable[[int, int], None], in_order: bool = False
            ) -> list[tuple[EpisodeRecord, Any]]:
        if self.workers <= 1 or in_order:  # this process's env and the caller's policy
            if self._env is None:
                env = PegInHoleEnv(self.config)
                self._env = EpisodeRecorder(env) if self.record else env
            out = []
            for k, episode in enumerate(plan):
                out.append(_run_one(self._env, policy, protocol, *episode))
                progress(k + 1, len(plan))
            return out
        size = max(1, min(MAX_SHARD, math.ceil(len(plan) / (4 * self.workers))))
        jobs = [(name, protocol, plan[i:i + size]) for i in range(0, len(plan), size)]
        out = []
        for _, got in self._pool.map_unordered(_worker_run, jobs):
            out += got
            progress(len(out), len(plan))
        return sorted(out, key=lambda pair: pair[0].episode)


@dataclass
class Evaluation:
    """What `evaluate_policies` produced: one summary per policy, every episode (policies in
    the order given, episodes by index) and the files written."""

    summaries: list[dict[str, Any]]
    records: list[EpisodeRecord]
    json_path: Path
    md_path: Path
    minari_path: Path | None = None


def evaluate_policies(config: PegInHoleConfig, policies: Sequence[str],
                      protocol: str = "known-location",
                      episodes: int | Mapping[str, int] | None = None, seed: int = 0, *,
                      protocols: ProtocolConfig | None = None, model_path: Path | None = None,
                      force: bool = False, workers: int | None = 1,
                      results: Path = Path("results"), stem: str | None = None,
                      header: str = "", minari_dataset: str | None = None,
                      progress: Callable[[str, int, int], None] | None = None,
                      earlier: Sequence[Mapping[str, Any]] = (), video: Path | None = None,
                      video_episodes: int = 1) -> Evaluation:
    """For each policy (by name): run the protocol's episodes, the same plan for every policy,
    and summarise; then write `results/<stem>.json` (summaries and every episode) and `.md`.

    `episodes`: a count for all policies, one per policy name, or None for the protocol's.
    `model_path`: a `pih train` model for the GP policies, refused if trained for another
    config unless `force`. `workers`: processes (None: all cores); the records do not depend
    on it. `minari_dataset`: also write every transition of the (single, step-based) policy as
    that local Minari dataset. `progress(policy, done, total)` is called with done = 0 when a
    policy starts and after each episode. `earlier`: episode records (as in the JSON) of an
    earlier run of the same policies, config and model, e.g. a shorter one: an episode whose
    policy, protocol, index and reset seed match is taken from them instead of run again, so a
    table can grow from 100 to 200 episodes by running only the new ones (the caller vouches
    that nothing else changed). `video`: also write an MP4 of each policy's first
    `video_episodes` episodes into this folder (`record_videos`; needs pih[video]). Input
    errors raise `EvaluationError` up front.
    """
    from learners.policies.core import make_policy

    protocols = protocols or ProtocolConfig()
    _check_protocol(protocol)
    if not policies:
        raise EvaluationError("no policy to evaluate")
    if episodes is None:
        episodes = protocols.default_episodes(protocol)
    counts = {name: int(episodes[name] if isinstance(episodes, Mapping) else episodes)
              for name in policies}
    if any(n < 1 for n in counts.values()):
        raise EvaluationError(f"episodes must be >= 1, got {counts}")
    if workers is not None and workers < 1:
        raise EvaluationError(f"workers must be >= 1, got {workers}")
    if video is not None:
        require_video_support()
        if video_episodes < 1:
            raise EvaluationError(f"video_episodes must be >= 1, got {video_episodes}")
    results = Path(results)
    if results.exists() and not results.is_dir():
        raise EvaluationError(f"results folder {results} is a file")
    model = _load_model(model_path, config, force)
    try:
        built = {name: make_policy(name, model, config=config) for name in policies}
    except ValueError as exc:
        raise EvaluationError(str(exc)) from exc
    if any(getattr(p, "needs_pose", False) for p in built.values()) \
            and not config.episode.observe_pose:
        # The pose is appended after everything else: the other policies read obs[:6].
        config = config.replace(observe_pose=True)
    if any(getattr(p, "needs_tilt", False) for p in built.values()) \
            and not config.episode.tilt_action:
        # Policies that only move get a level tilt appended (`run_episode`), bit-identical.
        config = config.replace(tilt_action=True)
    if minari_dataset is not None:
        _check_minari_target(minari_dataset, built)
        if earlier:
            raise EvaluationError("a Minari dataset needs every episode run: no earlier records")
    reusable = {(r["policy"], r["protocol"], int(r["episode"]), int(r["seed"])): r
                for r in earlier}
    n_workers = worker_count(workers, max(counts.values()))

    summaries, records, recorded = [], [], []
    with _Runner(config, model_path, model, minari_dataset is not None, n_workers) as runner:
        for name in policies:
            plan = [(i, s, o) for i, (s, o) in
                    enumerate(protocol_episodes(protocol, counts[name], seed, protocols))]
            kept = [EpisodeRecord(**reusable[key]) for key in
                    ((name, protocol, i, s) for i, s, _ in plan) if key in reusable]
            todo = [e for e in plan if (name, protocol, e[0], e[1]) not in reusable]
            in_order = bool(getattr(built[name], "learns_across_episodes", False))
            if in_order and kept and todo:  # its episodes depend on the earlier ones
                kept, todo = [], plan
            done = len(kept)
            if progress:
                progress(name, done, len(plan))
            got = runner.run(name, protocol, todo, built[name],
                             lambda d, t, n=name, k=done: progress(n, k + d, k + t)
                             if progress else None, in_order) if todo else []
            mine = sorted(kept + [record for record, _ in got], key=lambda r: r.episode)
            records += mine
            recorded += [episode for _, episode in got if episode is not None]
            summaries.append(summarize(mine))
            if video is not None:
                record_videos(config, name, built[name], protocol, plan[:video_episodes],
                              Path(video), mine)
    stem = stem or f"eval_{protocol}"
    json_path, md_path = results / f"{stem}.json", results / f"{stem}.md"
    write_results(summaries, records, json_path, md_path, header=header)
    minari_path = None
    if minari_dataset is not None:
        minari_path = write_minari_dataset(
            minari_dataset, recorded, config, policies[0],
            description=f"pih evaluate: policy {policies[0]}, protocol {protocol}, "
                        f"{counts[policies[0]]} episodes, seed {seed}")
    return Evaluation(summaries, records, json_path, md_path, minari_path)


def summarize(records: list[EpisodeRecord]) -> dict[str, Any]:
    """Success with its Wilson interval, probe counts, times, forces, failure reasons."""
    if not records:
        raise ValueError("no episodes to summarise")
    n = len(records)
    wins = [r for r in records if r.success]
    k = len(wins)
    lo, hi = wilson_interval(k, n)
    probes = np.array([r.probes for r in wins], dtype=float)
    times = np.array([r.time_to_insertion_s for r in wins], dtype=float)
    forces = np.array([r.peak_force_n for r in records])
    failures = Counter(r.failure for r in records if not r.success)
    return {
        "policy": records[0].policy, "protocol": records[0].protocol,
        "episodes": n, "successes": k, "success_rate": k / n, "wilson95": [lo, hi],
        "probes_per_success": _stats(probes),
        "time_to_insertion_s": _stats(times),
        "peak_force_n": {"mean": float(forces.mean()), "max": float(forces.max())},
        "failures": {str(key): v for key, v in sorted(failures.items(), key=str)},
    }


def _stats(values: np.ndarray) -> dict[str, float | None]:
    if values.size == 0:
        return {"mean": None, "median": None, "max": None}
    return {"mean": float(values.mean()), "median": float(np.median(values)),
            "max": float(values.max())}


def _fmt(value: float | None, spec: str) -> str:
    return "–" if value is None else format(value, spec)


def markdown_table(summaries: list[dict[str, Any]]) -> str:
    head = ("| protocol | policy | success | Wilson 95 % | probes/success mean (median, max) | "
            "time to insertion s mean (median) | peak force N mean (max) | failures |\n"
            "|---|---|---|---|---|---|---|---|\n")
    rows = []
    for s in summaries:
        p, t, f = s["probes_per_success"], s["time_to_insertion_s"], s["peak_force_n"]
        failures = ", ".join(f"{k}: {v}" for k, v in s["failures"].items()) or "none"
        rows.append(
            f"| {s['protocol']} | {s['policy']} | {s['successes']}/{s['episodes']} | "
            f"[{s['wilson95'][0]:.2f}, {s['wilson95'][1]:.2f}] | "
            f"{_fmt(p['mean'], '.2f')} ({_fmt(p['median'], '.0f')}, {_fmt(p['max'], '.0f')}) | "
            f"{_fmt(t['mean'], '.2f')} ({_fmt(t['median'], '.2f')}) | "
            f"{f['mean']:.2f} ({f['max']:.2f}) | {failures} |")
    return head + "\n".join(rows) + "\n"


def write_results(summaries: list[dict[str, Any]], records: list[EpisodeRecord],
                  json_path: str | Path, md_path: str | Path, header: str = "") -> None:
    """JSON (summaries plus every episode) and a Markdown table, each written atomically."""
    payload = {"summaries": summaries, "episodes": [asdict(r) for r in records],
               "versions": software_versions()}
    write_text_atomic(json_path, json.dumps(payload, indent=1))
    write_text_atomic(md_path, header + markdown_table(summaries))


# -- watching episodes: videos (pih evaluate --video) and a frame strip (pih render-strip) ---

def require_video_support() -> None:
    """Raise `EvaluationError` in one line when moviepy (the `pih[video]` extra), which
    Gymnasium's `save_video` writes MP4 files with, is missing."""
    try:
        import moviepy  # noqa: F401
    except ImportError:
        raise EvaluationError("--video needs moviepy: pip install 'pih[video]' (or "
                              "pip install moviepy)") from None


def record_videos(config: PegInHoleConfig, name: str, policy: Any, protocol: str,
                  plan: Plan, folder: Path, expected: Sequence[EpisodeRecord] = ()
                  ) -> list[Path]:
    """Run `plan`'s episodes again with frames drawn during every motion (render_mode
    "rgb_array_list", one frame per 1/render_fps s of simulated time) and write one MP4 per
    episode with Gymnasium's `save_video`, named `<policy>-<protocol>-episode-<i>.mp4`.
    Drawing changes no number, so each replay is the evaluated episode; a replay whose
    outcome differs from `expected` (the evaluation's records) is warned about."""
    from gymnasium.utils.save_video import save_video

    require_video_support()
    env = PegInHoleEnv(config, render_mode="rgb_array_list")
    by_index = {r.episode: r for r in expected}
    paths = []
    try:
        for index, seed, options in plan:
            record = run_episode(env, policy, protocol, index, seed, options)
            frames = env.render()
            prefix = f"{name}-{protocol}"
            save_video(frames, str(folder), episode_trigger=lambda _: True,
                       name_prefix=prefix, episode_index=index,
                       fps=env.metadata["render_fps"])
            paths.append(Path(folder) / f"{prefix}-episode-{index}.mp4")
            seen = by_index.get(index)
            if seen is not None and (seen.success, seen.probes) != (record.success,
                                                                     record.probes):
                warnings.warn(f"video of {name} episode {index}: the replay ended "
                              f"{record.success}/{record.probes} probes, the evaluation "
                              f"{seen.success}/{seen.probes} (a policy with state of its own?)",
                              UserWarning, stacklevel=2)
    finally:
        env.close()
    return paths


# The two episodes of the README's frame strip: an insertion on the nominal hole, and the
# closed form misled by a 3° tilted hole (a flat face on a tilted plate bears on the tilt's
# edge, so the moment tells the tilt, not the offset; results/VARIANTS.md). Offsets in m, from
# the taught pose.
STRIP_EPISODES = (
    ("insertion", "analytic", {}, (0.006, -0.004)),
    ("3° tilted hole", "analytic", {"hole_tilt_rad": math.radians(3.0)}, (0.0091, -0.0058)),
)


def episode_strip(config: PegInHoleConfig, out: Path, seed: int = 0) -> list[dict[str, Any]]:
    """Write a PNG of each `STRIP_EPISODES` episode under `config`, one row each: the state
    after the approach, then the state at the end of every step (probe), with the wrench the
    agent observed drawn as arrows; return each row's outcome and observed Fz per frame."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from learners.policies.core import make_policy

    rows = []
    for label, name, overrides, offset in STRIP_EPISODES:
        cfg = config.replace(**overrides)
        env = PegInHoleEnv(cfg, render_mode="rgb_array")
        policy = make_policy(name, config=cfg)
        try:
            obs, info = env.reset(seed=seed, options={"offset": offset})
            policy.reset()
            frames, titles, fz = [env.render()], ["after the approach"], [float(obs[2])]
            done, step = False, 0
            while not done:
                probes = info["probes"]
                obs, _, terminated, truncated, info = env.step(policy.act(obs, info))
                done, step = terminated or truncated, step + 1
                frames.append(env.render())
                if info["probes"] == probes:  # diverged on the lateral move: no probe
                    titles.append(f"step {step}: {info['failure']}, not probed")
                else:
                    titles.append(f"step {step}: {info['probe_stop']}, Fz {obs[2]:.1f} N")
                fz.append(float(obs[2]))
        finally:
            env.close()
        outcome = (f"inserted in {info['probes']} probes" if info["inserted"]
                   else f"{info['failure']} after {info['probes']} probes")
        rows.append({"label": label, "policy": name, "outcome": outcome, "frames": frames,
                     "titles": titles, "fz_n": fz})
    columns = max(len(row["frames"]) for row in rows)
    fig, axes = plt.subplots(len(rows), columns, squeeze=False,
                             figsize=(3.0 * columns, 2.7 * len(rows) + 0.5))
    for row, line in zip(rows, axes, strict=True):
        for k, ax in enumerate(line):
            ax.axis("off")
            if k < len(row["frames"]):
                ax.imshow(row["frames"][k][60:420, 100:540])  # the contact, less sky
                ax.set_title(row["titles"][k], fontsize=8)
        line[0].text(-0.05, 0.5, f"{row['label']}\n{row['policy']}:\n{row['outcome']}",
                     transform=line[0].transAxes, ha="right", va="center", fontsize=9)
    fig.suptitle("PegInHole-v0 (pih render-strip): red = observed force, 4 mm/N, ending at the "
                 "peg tip; blue = observed moment, 1 m/(N·m), at the sensor; the plate's near "
                 "half is drawn ghosted", fontsize=9)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp, dpi=90, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(out)  # atomic: a reader never sees half a PNG
    return [{k: v for k, v in row.items() if k != "frames"} for row in rows]
