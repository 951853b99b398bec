"""`pih train-rl`: SAC and PPO (Stable-Baselines3) on PegInHole-v0, seeded and resumable.

The agent sees the env through two fixed wrappers (`wrap_for_training`): `RescaleAction` to
[-1, 1] (±`episode.max_action_m` in metres) and `FixedObservationScale`, which divides the
wrench by the constant physical scales of `learners.models.rl_policy.observation_scale`.
The reward is the env's own (+1 on insertion, `episode.probe_cost` per probe, and with
`episode.charge_unused_probes`, the default, a terminal failure also costs `probe_cost` for every
probe left in `episode.max_probes`), otherwise unshaped. By default probes use
the `fast` contact model (measured equivalent to `reference`: results/CONTACT_EQUIVALENCE.md)
and the episode starts at the hover pose (approach mode "hover": the DMP approach is the same
every episode and would cost a quarter of the wall time); both are config keys, recorded in the
run and in the exported policy, and `pih train-rl --contact-model/--approach` chooses them.

A run folder holds
- `state.json`: settings, configuration, probes done, the committed checkpoint, per-segment
  training statistics; written atomically last, it is what makes a checkpoint count;
- `checkpoints/NNNNNNNN/`: the last resumable checkpoint (SB3 `model.zip`, and for SAC its
  `replay_buffer.pkl`; both pickle-based, for resuming our own run only);
- `policies/policy_NNNNNNNN.npz`: the exported actor after NNNNNNNN probes (0: untrained), one
  per checkpoint, pickle-free (`learners.models.rl_policy`); `policy.npz`: the latest.

Memory (`RLSettings.memory`, issue 23): "none" (the last wrench only, as before), "correction"
(the env's `episode.observe_correction`: accumulated correction and probe index appended),
"stack" (`HistoryStack`: the last `history` (observation, action) pairs) or "lstm"
(sb3-contrib's RecurrentPPO with MlpLstmPolicy; PPO only). All four export to `policy.npz`.

For SAC every checkpoint also writes `diagnostics/diag_NNNNNNNN.json` (`sac_diagnostics`):
the critic's Q against the discounted returns observed in the replay buffer, the entropy
coefficient, the actor's spread and saturation, and what the buffer holds. For memoryless and
stacked PPO it writes `ppo_diagnostics`: the Gaussian's spread, how far its mean lies outside
the action box, the value against the returns of the last rollout, and SB3's update statistics.

Training runs in segments that end at multiples of `checkpoint_every` probes (and at the
requested total). Each segment starts from the same state whether it follows the previous one
in memory or is loaded from its checkpoint: all random generators are reseeded from (seed,
probes done) and the envs are reset. So a run is a function of its seed, worker count and
checkpoint interval, and a killed run rerun with the same command continues where its last
checkpoint left off and ends where an uninterrupted run would.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import RescaleAction
from numpy.typing import NDArray

from learners.models.rl_policy import (
    ALGOS,
    OUTPUTS,
    POLICY_FILE,
    HistoryBuffer,
    MLPActor,
    action_bounds,
    config_differences,
    observation_scale,
    policy_sha256,
    save_policy,
)
from peg_env.atomic_io import atomic_writer, write_text_atomic
from peg_env.config import PegInHoleConfig, build_config
from peg_env.env import PegInHoleEnv

RUN_FORMAT = "pih.learners.rl.run"  # format tag: unchanged by the move
RUN_SCHEMA_VERSION = 1
STATE_FILE = "state.json"
CONTACT_MODELS = ("fast", "reference")
APPROACH_MODES = ("hover", "dmp")
MEMORIES = ("none", "correction", "stack", "lstm")
DIAGNOSTICS_DIR = "diagnostics"

# Defaults per algorithm. SAC: SB3's learning rate and batch, small nets (a 6-D wrench in, 2
# actions out), 2 gradient updates per probe (a probe, ~50 ms of simulation, costs far more
# than an update, ~3 ms, and probes are what the study counts), a buffer that holds every probe
# of a 20,000-probe study. Measured on the nominal task with 20 ms probes, 50 episodes per
# checkpoint every 500 probes: these settings 0, 42, 40, 49, 25, 49 insertions/50 up to 3,000
# probes; learning rate 1e-3, batch 128 and 4 updates per probe learn faster (43/50 at 500)
# but do not hold it (15, 1, 9, 0, 17). PPO: SB3's defaults with a 500-probe rollout (episodes
# are at most 10 probes long).
HYPERPARAMETERS: dict[str, dict[str, Any]] = {
    "sac": {"net_arch": [64, 64], "learning_rate": 3e-4, "batch_size": 256,
            "buffer_size": 100_000, "learning_starts": 100, "updates_per_probe": 2,
            "gamma": 0.99, "tau": 0.005},
    "ppo": {"net_arch": [64, 64], "learning_rate": 3e-4, "rollout_probes": 500,
            "batch_size": 100, "n_epochs": 10, "gamma": 0.99, "gae_lambda": 0.95,
            "clip_range": 0.2, "ent_coef": 0.0},
}
# Keys added after runs were committed without them (issue 23), at values that reproduce those
# runs exactly: a run folder that lacks them continues as if it had them. target_entropy -2 is
# SB3's "auto" (minus the action dimension); reward_scale 1 leaves the env's reward as it is.
# max_probes_terminal 0: the env's max_probes ending is a truncation, which SB3 bootstraps
# (the learner values the state as if the episode went on); 1: the learner sees it as the
# terminal state it is for the task (`MaxProbesTerminal`).
# log_std_init 0 (PPO): SB3's default, the Gaussian's starting log-std in unit actions (std 1 =
# ±max_action_m per axis); the final runs' PPO kept it near 1 and drifted out of the action box
# (results/rl_ppo_diagnosis/).
ADDED_HYPERPARAMETERS: dict[str, dict[str, Any]] = {
    "sac": {"target_entropy": -2.0, "reward_scale": 1.0, "max_probes_terminal": 0},
    "ppo": {"reward_scale": 1.0, "max_probes_terminal": 0, "log_std_init": 0.0},
}
for _algo, _added in ADDED_HYPERPARAMETERS.items():
    HYPERPARAMETERS[_algo].update(_added)
# RecurrentPPO (memory "lstm"): PPO's keys and the LSTM's width (one layer, under net_arch).
LSTM_HYPERPARAMETERS: dict[str, Any] = {"lstm_hidden_size": 64}


def hyperparameter_defaults(algo: str, memory: str = "none") -> dict[str, Any]:
    """The defaults of `algo` (with the LSTM's width for memory "lstm")."""
    out = dict(HYPERPARAMETERS[algo])
    if memory == "lstm":
        out.update(LSTM_HYPERPARAMETERS)
    return out


class RLError(ValueError):
    """Settings or a run folder that training cannot go on with; raised before any probe."""


# -- the env as the agent sees it --------------------------------------------------------------

class FixedObservationScale(gym.ObservationWrapper):
    """Observations divided by constant physical scales (float32): the normalisation is a
    stored constant of the policy, not running statistics that drift during training."""

    def __init__(self, env: gym.Env, scale: NDArray[np.float64]) -> None:
        super().__init__(env)
        self.scale = np.asarray(scale, dtype=np.float64)
        if self.scale.shape != env.observation_space.shape or not np.all(self.scale > 0):
            raise ValueError(f"scale must be positive with shape {env.observation_space.shape}")
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=self.scale.shape,
                                            dtype=np.float32)

    def observation(self, observation: Any) -> NDArray[np.float32]:
        return (np.asarray(observation, dtype=np.float64) / self.scale).astype(np.float32)


class HistoryStack(gym.Wrapper):
    """The observation as the last `k` (observation, unit action) pairs, oldest first,
    zero-padded at the episode's start (`learners.models.rl_policy.HistoryBuffer`, which the
    exported actor runs too). Sits on the scaled observation and the unit action."""

    def __init__(self, env: gym.Env, k: int) -> None:
        super().__init__(env)
        dim = int(np.prod(env.observation_space.shape))
        self.buffer = HistoryBuffer(k, dim, dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self.buffer.size,),
                                            dtype=np.float32)

    def reset(self, **kwargs: Any) -> tuple[NDArray[np.float32], dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return self.buffer.reset(obs), info

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self.buffer.push(action, obs), reward, terminated, truncated, info


class MaxProbesTerminal(gym.Wrapper):
    """The end of an episode by `episode.max_probes` reported as terminated (not truncated),
    so the learner does not bootstrap past the probe budget: for the task the episode is
    over there (the env keeps the Gymnasium convention, a limit truncates)."""

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if truncated and not terminated and info.get("failure") == "max_probes":
            terminated, truncated = True, False
        return obs, reward, terminated, truncated, info


class ScaledReward(gym.RewardWrapper):
    """The env's reward times a constant (a searched hyper-parameter); the episode monitor sits
    inside it, so logged returns stay the env's."""

    def __init__(self, env: gym.Env, scale: float) -> None:
        super().__init__(env)
        self.scale = float(scale)

    def reward(self, reward: float) -> float:
        return float(reward) * self.scale


def wrap_for_training(env: PegInHoleEnv, history: int = 0) -> gym.Env:
    """Actions in [-1, 1] (rescaled to the env's ±max_action_m), wrench divided by
    `observation_scale` of the env's configuration; with `history`, the last `history`
    (observation, action) pairs (`HistoryStack`)."""
    config = env.unwrapped.config
    low, high = action_bounds(config)
    assert np.allclose(low, env.action_space.low) and np.allclose(high, env.action_space.high)
    unit = np.ones(2, dtype=np.float32)
    wrapped = FixedObservationScale(RescaleAction(env, -unit, unit), observation_scale(config))
    return HistoryStack(wrapped, history) if history else wrapped


def make_training_env(config_dict: dict[str, Any], history: int = 0,
                      reward_scale: float = 1.0, max_probes_terminal: bool = False) -> gym.Env:
    """One wrapped env with SB3's episode monitor (top-level, so worker processes can build
    it from a plain dict)."""
    from stable_baselines3.common.monitor import Monitor

    env: gym.Env = wrap_for_training(PegInHoleEnv(build_config(config_dict)), history)
    env = Monitor(MaxProbesTerminal(env) if max_probes_terminal else env)
    return env if reward_scale == 1.0 else ScaledReward(env, reward_scale)


def make_vec_env(config: PegInHoleConfig, workers: int, history: int = 0,
                 reward_scale: float = 1.0, max_probes_terminal: bool = False) -> Any:
    """`workers` envs: in this process for 1, else one spawned process each (no MuJoCo state
    inherited via fork)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = [partial(make_training_env, config.to_dict(), history, reward_scale,
                   max_probes_terminal) for _ in range(workers)]
    return DummyVecEnv(fns) if workers == 1 else SubprocVecEnv(fns, start_method="spawn")


def training_config(config: PegInHoleConfig | None = None, contact_model: str = "fast",
                    approach_mode: str = "hover") -> PegInHoleConfig:
    """The configuration a run trains in: `config` with the contact model and approach mode
    set explicitly."""
    if contact_model not in CONTACT_MODELS:
        raise RLError(f"contact model must be one of {CONTACT_MODELS}, got {contact_model!r}")
    if approach_mode not in APPROACH_MODES:
        raise RLError(f"approach mode must be one of {APPROACH_MODES}, got {approach_mode!r}")
    return (config or PegInHoleConfig()).replace(model=contact_model, mode=approach_mode)


# -- settings ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class RLSettings:
    """What a run is a function of (with the configuration): algorithm, seed, worker count,
    checkpoint interval (probes) and hyper-parameters (overrides of `HYPERPARAMETERS`)."""

    algo: str = "sac"
    seed: int = 0
    workers: int = 1
    checkpoint_every: int = 500
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    memory: str = "none"
    history: int = 4  # memory "stack": (observation, action) pairs the agent sees

    def resolved(self) -> dict[str, Any]:
        """The algorithm's defaults with the overrides applied, checked."""
        if self.algo not in ALGOS:
            raise RLError(f"algo must be one of {ALGOS}, got {self.algo!r}")
        if self.memory not in MEMORIES:
            raise RLError(f"memory must be one of {MEMORIES}, got {self.memory!r}")
        if self.memory == "lstm" and self.algo != "ppo":
            raise RLError("memory 'lstm' is RecurrentPPO (sb3-contrib): use it with algo ppo")
        if self.memory == "stack" and (isinstance(self.history, bool) or not isinstance(
                self.history, int) or not 1 <= self.history <= 64):
            raise RLError(f"history must be an integer from 1 to 64, got {self.history!r}")
        defaults = hyperparameter_defaults(self.algo, self.memory)
        unknown = sorted(set(self.hyperparameters) - set(defaults))
        if unknown:
            raise RLError(f"unknown {self.algo} hyper-parameters {unknown}; expected some of "
                          f"{sorted(defaults)}")
        out = dict(defaults)
        for key, value in self.hyperparameters.items():
            out[key] = _coerce_hyperparameter(key, value, defaults[key])
        return out

    @property
    def stack(self) -> int:
        """Pairs in the observation (0: no history)."""
        return self.history if self.memory == "stack" else 0

    def env_config(self, config: PegInHoleConfig) -> PegInHoleConfig:
        """The configuration the agent trains in: memory "correction" turns on
        `episode.observe_correction`."""
        if self.memory == "correction" and not config.episode.observe_correction:
            return config.replace(observe_correction=True)
        return config

    def check(self, probes: int | None = None) -> dict[str, Any]:
        """Validate everything up front; returns the resolved hyper-parameters."""
        hp = self.resolved()
        for name in ("workers", "checkpoint_every"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise RLError(f"{name} must be an integer >= 1, got {value!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise RLError(f"seed must be an integer >= 0, got {self.seed!r}")
        step = self.step_probes(hp)
        if self.checkpoint_every % step:
            raise RLError(f"checkpoint_every ({self.checkpoint_every}) must be a multiple of "
                          f"{step} probes ({self._step_reason(hp)})")
        if probes is not None and (probes < 1 or probes % step):
            raise RLError(f"probes ({probes}) must be a positive multiple of {step} "
                          f"({self._step_reason(hp)}); e.g. {max(step, probes // step * step)}")
        return hp

    def step_probes(self, hp: dict[str, Any]) -> int:
        """Probes per indivisible unit of training: one step of every worker (SAC), one
        rollout (PPO)."""
        if self.algo == "ppo":
            if hp["rollout_probes"] % self.workers:
                raise RLError(f"rollout_probes ({hp['rollout_probes']}) must be a multiple of "
                              f"workers ({self.workers})")
            return hp["rollout_probes"]
        return self.workers

    def _step_reason(self, hp: dict[str, Any]) -> str:
        return ("one PPO rollout" if self.algo == "ppo"
                else f"one step of each of the {self.workers} workers")

    def to_dict(self) -> dict[str, Any]:
        """What the run records (memory only when there is one, so memoryless runs committed
        before it continue unchanged)."""
        out = {"algo": self.algo, "seed": self.seed, "workers": self.workers,
               "checkpoint_every": self.checkpoint_every, "hyperparameters": self.resolved()}
        if self.memory != "none":
            out["memory"] = self.memory
        if self.stack:
            out["history"] = self.history
        return out


def _coerce_hyperparameter(key: str, value: Any, default: Any) -> Any:
    if isinstance(default, list):
        if not isinstance(value, list | tuple) or not value or not all(
                isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in value):
            raise RLError(f"{key} must be a non-empty list of positive layer widths, "
                          f"got {value!r}")
        return [int(v) for v in value]
    if isinstance(default, float) and key in ("target_entropy", "log_std_init"):  # any finite
        if isinstance(value, bool) or not isinstance(value, int | float) or \
                not np.isfinite(value):
            raise RLError(f"{key} must be a finite number, got {value!r}")
        return float(value)
    if key == "max_probes_terminal":
        if value not in (0, 1) or isinstance(value, float) and not float(value).is_integer():
            raise RLError(f"{key} must be 0 or 1 (or false / true), got {value!r}")
        return int(value)
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int | float) or int(value) != value \
                or value < (0 if key == "learning_starts" else 1):
            raise RLError(f"{key} must be a positive integer, got {value!r}")
        return int(value)
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value) \
            or value < 0:
        raise RLError(f"{key} must be a finite number >= 0, got {value!r}")
    return float(value)


def segment_seed(seed: int, probes_done: int) -> int:
    """Seed of every generator for the segment starting after `probes_done` probes."""
    return int(np.random.SeedSequence([seed, probes_done]).generate_state(1)[0] % (2**31 - 1))


# -- models ------------------------------------------------------------------------------------

SB3_CONTRIB_EXTRA = ("memory 'lstm' needs sb3-contrib (RecurrentPPO): pip install -e "
                     "\".[rl]\"")


def _algorithm(algo: str, memory: str = "none") -> type:
    from stable_baselines3 import PPO, SAC

    if memory == "lstm":
        try:
            from sb3_contrib import RecurrentPPO
        except ImportError:
            raise RLError(SB3_CONTRIB_EXTRA) from None
        return RecurrentPPO
    return SAC if algo == "sac" else PPO


def new_model(settings: RLSettings, env: Any) -> Any:
    """A fresh SB3 model on `env`, its networks initialised from `settings.seed`."""
    hp = settings.resolved()
    policy_kwargs: dict[str, Any] = {"net_arch": list(hp["net_arch"])}
    if settings.memory == "lstm":
        policy_kwargs["lstm_hidden_size"] = hp["lstm_hidden_size"]
    if settings.algo == "ppo":
        policy_kwargs["log_std_init"] = hp["log_std_init"]
    common = {"policy": "MlpLstmPolicy" if settings.memory == "lstm" else "MlpPolicy",
              "env": env, "seed": settings.seed, "device": "cpu",
              "verbose": 0, "learning_rate": hp["learning_rate"], "gamma": hp["gamma"],
              "policy_kwargs": policy_kwargs}
    if settings.algo == "sac":
        target = hp["target_entropy"]
        return _algorithm("sac")(
            **common, buffer_size=hp["buffer_size"], learning_starts=hp["learning_starts"],
            batch_size=hp["batch_size"], tau=hp["tau"], train_freq=1,
            gradient_steps=hp["updates_per_probe"] * settings.workers,
            target_entropy="auto" if target == -2.0 else target)
    return _algorithm("ppo", settings.memory)(
        **common, n_steps=hp["rollout_probes"] // settings.workers, batch_size=hp["batch_size"],
        n_epochs=hp["n_epochs"], gae_lambda=hp["gae_lambda"], clip_range=hp["clip_range"],
        ent_coef=hp["ent_coef"])


def export_actor(model: Any, algo: str, config: PegInHoleConfig,
                 metadata: dict[str, Any] | None = None, history: int = 0) -> MLPActor:
    """The deterministic actor of an SB3 model as numpy arrays: SAC's `latent_pi` + `mu`, then
    tanh; PPO's `mlp_extractor.policy_net` + `action_net`, then clipping to [-1, 1]; for
    RecurrentPPO its actor LSTM first. Refuses a network it would not reproduce exactly (a
    feature extractor other than flattening, gSDE, an activation other than ReLU/Tanh, an LSTM
    of more than one layer or shared with the critic). `history`: the pairs the agent sees
    (memory "stack")."""
    import torch.nn as nn
    from stable_baselines3.common.torch_layers import FlattenExtractor

    lstm = None
    policy = model.policy
    if hasattr(policy, "lstm_actor"):  # sb3-contrib's RecurrentActorCriticPolicy
        layer = policy.lstm_actor
        if layer.num_layers != 1 or layer.bidirectional or policy.shared_lstm or \
                getattr(layer, "proj_size", 0):
            raise RLError("can only export a single-layer, unshared, unidirectional LSTM")
        lstm = tuple(t.detach().cpu().numpy().astype(np.float64) for t in (
            layer.weight_ih_l0, layer.weight_hh_l0))
        lstm = (*lstm, (layer.bias_ih_l0.detach().cpu().numpy().astype(np.float64)
                        + layer.bias_hh_l0.detach().cpu().numpy().astype(np.float64)))
    if algo == "sac":
        actor = model.policy.actor
        if actor.use_sde:
            raise RLError("cannot export a SAC actor with gSDE")
        extractor, body, head = actor.features_extractor, actor.latent_pi, actor.mu
    else:
        policy = model.policy
        if policy.squash_output or policy.use_sde:
            raise RLError("cannot export a PPO policy with gSDE or squashed output")
        extractor = policy.pi_features_extractor
        body, head = policy.mlp_extractor.policy_net, policy.action_net
    if type(extractor) is not FlattenExtractor:
        raise RLError(f"cannot export feature extractor {type(extractor).__name__}")
    weights, biases, activations = [], [], []
    for module in [*body, head]:
        if isinstance(module, nn.Linear):
            weights.append(module.weight.detach().cpu().numpy().astype(np.float64))
            biases.append(module.bias.detach().cpu().numpy().astype(np.float64))
            activations.append("identity")
        elif type(module) in (nn.ReLU, nn.Tanh) and activations and \
                activations[-1] == "identity":
            activations[-1] = "relu" if type(module) is nn.ReLU else "tanh"
        else:
            raise RLError(f"cannot export layer {module!r} of the {algo} actor")
    if activations[-1] != "identity":
        raise RLError("the actor's last layer must be linear")
    low, high = action_bounds(config)
    return MLPActor(weights, biases, activations, OUTPUTS[algo], observation_scale(config), low,
                    high, algo, config.to_dict(), config.config_hash(), dict(metadata or {}),
                    history, lstm)


def _versions(memory: str = "none") -> dict[str, str]:
    import stable_baselines3
    import torch

    from learners.runtime.versions import software_versions

    out = {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__}
    if memory == "lstm":
        import sb3_contrib

        out["sb3_contrib"] = sb3_contrib.__version__
    return {**out, **software_versions()}


# -- the run folder ----------------------------------------------------------------------------

@dataclass
class RLRun:
    """A run folder and its committed state (`state.json`)."""

    path: Path
    state: dict[str, Any]

    @property
    def probes_done(self) -> int:
        return int(self.state["probes_done"])

    @property
    def config(self) -> PegInHoleConfig:
        return build_config(self.state["config"])

    def policies(self) -> dict[int, Path]:
        """Exported actor per training probes, for every committed checkpoint."""
        return {int(k): self.path / v for k, v in sorted(self.state["policies"].items(),
                                                         key=lambda kv: int(kv[0]))}

    @property
    def policy_path(self) -> Path:
        return self.path / POLICY_FILE


def read_run(path: str | os.PathLike[str]) -> RLRun | None:
    """The run in `path`, or None if it has not committed any state yet."""
    path = Path(path)
    state_path = path / STATE_FILE
    if not state_path.is_file():
        return None
    try:
        state = json.loads(state_path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise RLError(f"{state_path}: unreadable run state ({exc})") from exc
    if not isinstance(state, dict) or state.get("format") != RUN_FORMAT:
        raise RLError(f"{path} is not a pih train-rl run folder ({STATE_FILE} has another "
                      "format)")
    if state.get("schema_version") != RUN_SCHEMA_VERSION:
        raise RLError(f"{state_path}: schema version {state.get('schema_version')} is not "
                      f"supported (this code reads {RUN_SCHEMA_VERSION})")
    return RLRun(path, state)


def settings_differences(recorded: dict[str, Any], settings: RLSettings) -> list[str]:
    """What differs between a run's recorded settings and `settings` ("key=old (asked:
    new)"); a hyper-parameter added since the run was recorded counts as its default
    (`ADDED_HYPERPARAMETERS`: the run trained as with it)."""
    old, new = dict(recorded), settings.to_dict()
    added = ADDED_HYPERPARAMETERS.get(str(old.get("algo")), {})
    if isinstance(old.get("hyperparameters"), dict):
        old["hyperparameters"] = {**added, **old["hyperparameters"]}
    return [f"{k}={old.get(k)!r} (asked: {new[k]!r})" for k in new if old.get(k) != new[k]]


def _check_same_run(run: RLRun, settings: RLSettings, config: PegInHoleConfig) -> None:
    """Refuse to continue a run with other settings or configuration (it would no longer be
    a function of them)."""
    differs = settings_differences(run.state["settings"], settings)
    # a config key added since the run started counts as its default (the run's physics)
    trained = {section: {**keys, **run.state["config"].get(section, {})}
               for section, keys in PegInHoleConfig().to_dict().items()}
    differs += config_differences(trained, config.to_dict(), skip=())
    if differs:
        raise RLError(f"{run.path} was trained with {'; '.join(differs)}; rerun with the same "
                      "options to continue it, or choose another --out")


def _fsync_file(path: Path) -> None:
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


def _write_state(run: RLRun) -> None:
    write_text_atomic(run.path / STATE_FILE, json.dumps(run.state, indent=1, sort_keys=True))


def _export(run: RLRun, model: Any, settings: RLSettings, config: PegInHoleConfig,
            probes: int) -> str:
    """Write the actor after `probes` probes into policies/; returns its relative path."""
    rel = f"policies/policy_{probes:08d}.npz"
    wrappers = "RescaleAction to [-1, 1]; FixedObservationScale(obs_scale)"
    if settings.stack:
        wrappers += f"; HistoryStack({settings.stack})"
    metadata = {"probes": probes, "settings": settings.to_dict(),
                "versions": _versions(settings.memory), "wrappers": wrappers,
                "torch_threads": _torch_threads()}
    save_policy(export_actor(model, settings.algo, config, metadata, settings.stack),
                run.path / rel)
    return rel


def _sync_latest(run: RLRun) -> None:
    """Make `policy.npz` the actor of the last committed checkpoint."""
    policies = run.policies()
    if not policies:
        return
    latest = policies[max(policies)]
    target = run.policy_path
    if target.is_file() and policy_sha256(target) == policy_sha256(latest):
        return
    with atomic_writer(target) as fh:
        fh.write(latest.read_bytes())


def _checkpoint(run: RLRun, model: Any, settings: RLSettings, config: PegInHoleConfig,
                probes: int, segment: dict[str, Any]) -> None:
    """Write model (and replay buffer), export the actor, then commit `state.json`; older
    checkpoints are removed only after the commit, so a kill at any moment leaves one."""
    name = f"{probes:08d}"
    folder = run.path / "checkpoints" / name
    if folder.exists():  # left by a run killed before it committed this checkpoint
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    model.save(folder / "model.zip")
    _fsync_file(folder / "model.zip")
    if settings.algo == "sac":
        model.save_replay_buffer(folder / "replay_buffer.pkl")
        _fsync_file(folder / "replay_buffer.pkl")
        diagnostics: dict[str, Any] | None = sac_diagnostics(model, settings, probes)
    else:
        diagnostics = ppo_diagnostics(model, settings, probes) \
            if settings.memory != "lstm" else None
    if diagnostics is not None:
        write_text_atomic(run.path / DIAGNOSTICS_DIR / f"diag_{name}.json", json.dumps(
            diagnostics, indent=1, sort_keys=True))
    run.state["policies"][str(probes)] = _export(run, model, settings, config, probes)
    run.state["probes_done"] = probes
    run.state["checkpoint"] = f"checkpoints/{name}"
    run.state["history"].append(segment)
    _write_state(run)
    _sync_latest(run)
    for other in (run.path / "checkpoints").iterdir():
        if other.name != name:
            shutil.rmtree(other, ignore_errors=True)


def _torch_threads() -> int:
    import torch

    return torch.get_num_threads()


class _Tally:
    """SB3 callback factory: reports probes done and counts the training episodes that end."""

    def __init__(self, progress: Callable[[int, int], None] | None, total: int) -> None:
        from stable_baselines3.common.callbacks import BaseCallback

        tally = self

        class Callback(BaseCallback):
            def _on_step(self) -> bool:
                for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
                    if done:
                        tally.episodes += 1
                        tally.successes += bool(info.get("inserted"))
                        tally.returns += float(info["episode"]["r"])
                if progress is not None:
                    progress(self.num_timesteps, total)
                return True

        self.callback = Callback()
        self.episodes = self.successes = 0
        self.returns = 0.0


def train_rl(out: str | os.PathLike[str], probes: int, settings: RLSettings,
             config: PegInHoleConfig | None = None,
             progress: Callable[[int, int], None] | None = None) -> RLRun:
    """Train (or continue training) the run in `out` up to `probes` probes in total.

    `config` is the training configuration (see `training_config`; default: the paper's with
    fast contact and hover). A run folder that exists continues from its last checkpoint; it
    must have been started with the same settings and configuration (`RLError` otherwise).
    `progress(probes_done, probes)` is called after every step of the workers. Returns the
    committed run; `run.policy_path` is the exported actor.
    """
    settings.check(probes)
    config = settings.env_config(config or training_config())
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RLError(f"{out} is a file, not a run folder")
    run = read_run(out)
    if run is None and out.is_dir() and any(
            not p.name.startswith(".") and p.name not in ("policies", "checkpoints")
            for p in out.iterdir()):
        raise RLError(f"{out} holds files but no {STATE_FILE}: not a pih train-rl run folder; "
                      "choose another --out")
    if run is None:
        run = RLRun(out, {"format": RUN_FORMAT, "schema_version": RUN_SCHEMA_VERSION,
                          "settings": settings.to_dict(), "config": config.to_dict(),
                          "config_hash": config.config_hash(), "probes_done": 0,
                          "checkpoint": None, "policies": {}, "history": []})
    else:
        _check_same_run(run, settings, config)
    if run.probes_done >= probes:
        _sync_latest(run)
        return run
    import torch

    torch.set_num_threads(1)  # updates are small; one thread keeps them deterministic
    out.mkdir(parents=True, exist_ok=True)
    hp = settings.resolved()
    env = make_vec_env(config, settings.workers, settings.stack, hp["reward_scale"],
                       bool(hp["max_probes_terminal"]))
    try:
        loaded: str | None = run.state["checkpoint"]
        if loaded is None:
            model = new_model(settings, env)
            if "0" not in run.state["policies"]:
                run.state["policies"]["0"] = _export(run, model, settings, config, 0)
                _write_state(run)
        else:
            model = _algorithm(settings.algo, settings.memory).load(
                out / loaded / "model.zip", env=env, device="cpu")
            if settings.algo == "sac":
                model.load_replay_buffer(out / loaded / "replay_buffer.pkl")
            if model.num_timesteps != run.probes_done:
                raise RLError(f"{out / loaded}: the model has {model.num_timesteps} probes, "
                              f"{STATE_FILE} says {run.probes_done}")
        done = run.probes_done
        while done < probes:
            stop = min((done // settings.checkpoint_every + 1) * settings.checkpoint_every,
                       probes)
            model.set_random_seed(segment_seed(settings.seed, done))
            model._last_obs = None  # reset every env: a segment never continues an episode
            tally = _Tally(progress, probes)
            start = time.perf_counter()
            model.learn(stop - done, callback=tally.callback, reset_num_timesteps=False)
            if model.num_timesteps != stop:
                raise RuntimeError(f"SB3 trained to {model.num_timesteps} probes, "
                                   f"expected {stop}")
            segment = {"start": done, "stop": stop, "loaded_checkpoint": loaded,
                       "wall_s": time.perf_counter() - start, "episodes": tally.episodes,
                       "successes": tally.successes,
                       "mean_return": tally.returns / max(tally.episodes, 1)}
            _checkpoint(run, model, settings, config, stop, segment)
            done, loaded = stop, None
    finally:
        try:
            env.close()
        except (BrokenPipeError, EOFError, ConnectionError):  # workers gone (Ctrl-C hit them)
            pass
    return run


# -- SAC diagnostics ---------------------------------------------------------------------------

def replay_returns(obs: NDArray[Any], next_obs: NDArray[Any], rewards: NDArray[Any],
                   dones: NDArray[Any], timeouts: NDArray[Any], gamma: float
                   ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]]:
    """Discounted return observed from each transition of one env's replay stream (time
    order): G_t = r_t + γ G_{t+1} within an episode. Returns (G, defined, truncated): G is
    NaN where the episode was cut without an end (a segment restarts the envs; the stream's
    last episode), `truncated` marks episodes ended by a limit (max_probes), whose G counts
    no tail although SAC bootstraps there."""
    n = len(rewards)
    g = np.full(n, np.nan)
    truncated = np.zeros(n, dtype=bool)
    tail, tail_trunc = np.nan, False
    for t in range(n - 1, -1, -1):
        if dones[t]:
            tail, tail_trunc = 0.0, bool(timeouts[t])
        elif t + 1 >= n or not np.array_equal(next_obs[t], obs[t + 1]):
            tail, tail_trunc = np.nan, False  # cut: the next row starts another episode
        g[t] = rewards[t] + gamma * tail
        truncated[t] = tail_trunc
        tail = g[t]
    return g, ~np.isnan(g), truncated


def _q_vs_return(q: NDArray[np.float64], g: NDArray[np.float64]) -> dict[str, Any]:
    if len(g) == 0:
        return {"n": 0}
    corr = float(np.corrcoef(q, g)[0, 1]) if len(g) > 2 and np.std(q) > 0 and \
        np.std(g) > 0 else None
    return {"n": int(len(g)), "q_mean": float(np.mean(q)), "return_mean": float(np.mean(g)),
            "bias_mean": float(np.mean(q - g)), "abs_error_mean": float(np.mean(np.abs(q - g))),
            "corr": corr}


def sac_diagnostics(model: Any, settings: RLSettings, probes: int,
                    start_obs: NDArray[np.float32] | None = None) -> dict[str, Any]:
    """What SAC believes against what it saw, at a checkpoint (env reward units, i.e. divided
    by `reward_scale`):

    - `q_replay`: the critic's min(Q1, Q2)(s, a) on every replay transition whose episode
      ended, against the discounted return that followed it (`replay_returns`): all, and the
      last `checkpoint_every` probes (`recent`), episodes ended by a terminal state only
      (`terminal`; the truncated ones are bootstrapped by SAC and counted apart);
    - `q_start`: Q(s0, π(s0)) of the deterministic actor at the episodes' first observation
      (the hover reading, the same for every episode of the nominal task) and the mean return
      observed from the buffer's episode starts;
    - the entropy coefficient α (and its target), the actor's log-std and how often its
      deterministic action is saturated (|a| > 0.99) on the buffer's observations;
    - the buffer: transitions, episodes ended, their success and failure shares, mean reward,
      mean |action| and share of actions at the bound, per all and recent.

    Reads the model only: no generator is drawn from (the next segment reseeds anyway)."""
    import torch

    hp = settings.resolved()
    scale = hp["reward_scale"]
    buf = model.replay_buffer
    size = buf.buffer_size if buf.full else buf.pos
    order = np.r_[buf.pos:buf.buffer_size, 0:buf.pos] if buf.full else np.arange(size)
    rows: dict[str, list[Any]] = {k: [] for k in ("obs", "act", "g", "ok", "trunc", "recent",
                                                  "start", "reward", "done", "tout")}
    recent_from = max(0, size - settings.checkpoint_every // settings.workers)
    for e in range(buf.n_envs):
        obs = buf.observations[order, e]
        nxt = buf.next_observations[order, e]
        rew = buf.rewards[order, e].astype(np.float64) / scale
        done = buf.dones[order, e].astype(bool)
        tout = buf.timeouts[order, e].astype(bool)
        g, ok, trunc = replay_returns(obs, nxt, rew, done, tout, hp["gamma"])
        start = np.ones(size, dtype=bool)
        start[1:] = ~(~done[:-1] & np.all(nxt[:-1] == obs[1:], axis=tuple(range(1, obs.ndim))))
        for key, value in (("obs", obs), ("act", buf.actions[order, e]), ("g", g), ("ok", ok),
                           ("trunc", trunc), ("start", start), ("reward", rew),
                           ("done", done), ("tout", tout)):
            rows[key].append(value)
        rows["recent"].append(np.arange(size) >= recent_from)
    cat = {k: np.concatenate(v) if v else np.zeros(0) for k, v in rows.items()}
    policy = model.policy
    with torch.no_grad():
        obs_t = torch.as_tensor(cat["obs"], dtype=torch.float32)
        act_t = torch.as_tensor(cat["act"], dtype=torch.float32)
        q1, q2 = (q.squeeze(-1).numpy().astype(np.float64) / scale
                  for q in policy.critic(obs_t, act_t))
        mean_actions, log_std, _ = policy.actor.get_action_dist_params(obs_t)
        det = torch.tanh(mean_actions)
        qmin = np.minimum(q1, q2)
        if start_obs is None:
            start_obs = cat["obs"][cat["start"]][:1] if cat["start"].any() else None
        q_start = None
        if start_obs is not None:
            s0 = torch.as_tensor(np.atleast_2d(start_obs), dtype=torch.float32)
            a0 = policy.actor(s0, deterministic=True)
            q_start = [float(min(a, b)) / scale for a, b in zip(
                *(q.squeeze(-1).numpy() for q in policy.critic(s0, a0)), strict=True)]
    ok, trunc, recent = cat["ok"], cat["trunc"], cat["recent"]
    q_replay = {"all": _q_vs_return(qmin[ok], cat["g"][ok]),
                "recent": _q_vs_return(qmin[ok & recent], cat["g"][ok & recent]),
                "terminal": _q_vs_return(qmin[ok & ~trunc], cat["g"][ok & ~trunc]),
                "truncated": _q_vs_return(qmin[ok & trunc], cat["g"][ok & trunc]),
                "q1_minus_q2_abs_mean": float(np.mean(np.abs(q1 - q2))) if len(q1) else None}
    starts = cat["start"] & ok
    ent = model.log_ent_coef.exp().item() if model.log_ent_coef is not None else \
        float(model.ent_coef_tensor.item())

    def buffer_stats(mask: NDArray[np.bool_]) -> dict[str, Any]:
        acts = cat["act"][mask]
        ends = mask & cat["done"]
        success = ends & (cat["reward"] > 0.5)
        return {"transitions": int(mask.sum()), "episodes_ended": int(ends.sum()),
                "success_share_of_ended": float(success.sum() / max(ends.sum(), 1)),
                "truncated_share_of_ended": float((ends & cat["tout"]).sum()
                                                  / max(ends.sum(), 1)),
                "terminal_failure_share_of_ended": float(
                    (ends & ~success & ~cat["tout"]).sum() / max(ends.sum(), 1)),
                "reward_mean": float(cat["reward"][mask].mean()) if mask.any() else None,
                "action_abs_mean": float(np.abs(acts).mean()) if len(acts) else None,
                "action_at_bound_share": float((np.abs(acts) > 0.99).mean())
                if len(acts) else None}

    return {"probes": probes, "reward_scale": scale, "gamma": hp["gamma"],
            "ent_coef": float(ent), "target_entropy": float(model.target_entropy),
            "q_replay": q_replay,
            "q_start": {"q_deterministic": q_start, "return_mean_from_starts":
                        float(cat["g"][starts].mean()) if starts.any() else None,
                        "episode_starts": int(starts.sum())},
            "actor": {"log_std_mean": float(log_std.mean()),
                      "deterministic_abs_mean": float(det.abs().mean()),
                      "deterministic_at_bound_share": float((det.abs() > 0.99).float().mean()),
                      "deterministic_recent_at_bound_share": float(
                          (det[torch.as_tensor(recent)].abs() > 0.99).float().mean())
                      if recent.any() else None},
            "buffer": {"all": buffer_stats(np.ones(len(ok), dtype=bool)),
                       "recent": buffer_stats(recent)}}


# -- PPO diagnostics ---------------------------------------------------------------------------

PPO_LOGGED = ("approx_kl", "clip_fraction", "entropy_loss", "explained_variance", "value_loss",
              "policy_gradient_loss")


def ppo_diagnostics(model: Any, settings: RLSettings, probes: int) -> dict[str, Any]:
    """What PPO's policy is, at a checkpoint, on the observations of its last rollout (unit
    actions, [-1, 1] = ±`episode.max_action_m`; returns in env reward units):

    - `actor`: the Gaussian's std per axis, and its mean before the env's clipping: mean and
      90th percentile of |μ|, and the share of components with |μ| > 1 (outside the action
      box, where every sample near the mean is clipped to the bound and the outcome no longer
      depends on μ, so nothing pulls it back);
    - `value`: the critic's V(s) against the λ-returns PPO trained it on, and their explained
      variance;
    - `rollout`: probes, episode starts and insertions in it;
    - `train`: SB3's statistics of the last update (`PPO_LOGGED`), when its logger kept them.

    Why: the final runs' PPO peaks early and collapses (results/rl_final), and SB3's clipped
    Gaussian can drift out of the box unseen. Reads the model only: no generator is drawn."""
    import torch

    hp = settings.resolved()
    scale = hp["reward_scale"]
    buf = model.rollout_buffer
    # (probes, envs, ...) or, once SB3 has trained on it, flattened to (probes × envs, ...)
    obs = buf.observations.reshape(-1, *buf.obs_shape)
    with torch.no_grad():
        dist = model.policy.get_distribution(torch.as_tensor(obs, dtype=torch.float32))
        mu = dist.distribution.mean.numpy().astype(np.float64)
        std = dist.distribution.stddev.numpy().astype(np.float64)
    values = buf.values.reshape(-1).astype(np.float64) / scale
    returns = buf.returns.reshape(-1).astype(np.float64) / scale
    spread = float(np.var(returns))
    explained = None if spread == 0 else float(1.0 - np.var(returns - values) / spread)
    rewards = buf.rewards.reshape(-1).astype(np.float64) / scale
    logged = getattr(model.logger, "name_to_value", {}) if model.logger is not None else {}
    return {"algo": "ppo", "probes": probes, "reward_scale": scale, "gamma": hp["gamma"],
            "gae_lambda": hp["gae_lambda"], "ent_coef": hp["ent_coef"],
            "actor": {"std": [float(v) for v in std.mean(axis=0)],
                      "mean_abs_mean": float(np.abs(mu).mean()),
                      "mean_abs_p90": float(np.quantile(np.abs(mu), 0.9)),
                      "mean_outside_box_share": float((np.abs(mu) > 1.0).mean())},
            "value": {"value_mean": float(values.mean()), "return_mean": float(returns.mean()),
                      "explained_variance": explained},
            "rollout": {"probes": int(len(rewards)),
                        "episode_starts": int(buf.episode_starts.sum()),
                        "insertions": int((rewards > 0.5).sum())},
            "train": {k: float(logged[f"train/{k}"]) for k in PPO_LOGGED
                      if f"train/{k}" in logged}}
