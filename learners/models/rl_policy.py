"""The RL policy file (`policy.npz`) and its inference in numpy, so evaluating a trained agent
needs neither torch nor pickle.

`pih train-rl` trains on the env behind two fixed wrappers (`learners.models.rl`): actions in
[-1, 1] (rescaled to ±`episode.max_action_m`) and observations divided by the constant physical
scales
of `observation_scale`. The exported file holds the deterministic actor of the trained agent as
plain float arrays, one weight matrix and bias per linear layer with its activation, and the
output squash ("tanh": SAC's squashed Gaussian mean; "clip": PPO's Gaussian mean clipped to the
box), together with the observation scales, the action bounds (m), the algorithm, the training
configuration and its hash, and a schema version. Evaluating it is

    a = squash(W_L · act(… act(W_1 · (obs / obs_scale) + b_1) …) + b_L)   in [-1, 1]
    action_m = low + (a + 1) / 2 · (high - low)

Memory (issue 23). With `episode.observe_correction` the observation itself carries the
accumulated correction and probe index, and the file is as above. Two layouts add optional keys
(a file without them is byte-for-byte what a memoryless export always was):

- `history` (int k >= 1): the actor's input is the last k (observation, action) pairs, oldest
  first, each the scaled observation and the unit action in [-1, 1] that led to it (the reset
  observation comes with a zero action), zero-padded at the episode's start
  (`HistoryBuffer`, the same code as the training wrapper `learners.models.rl.HistoryStack`);
- `lstm_W_ih` (4H, obs_dim), `lstm_W_hh` (4H, H), `lstm_b` (4H,): one LSTM layer before the MLP
  (sb3-contrib's RecurrentPPO, gates in PyTorch's order i, f, g, o; `lstm_b` is the sum of its
  two biases), its state zeroed at the episode's start:

    z = W_ih · (obs / obs_scale) + W_hh · h + b;  i, f, g, o = σ(z_i), σ(z_f), tanh(z_g), σ(z_o)
    c = f ⊙ c + i ⊙ g;  h = o ⊙ tanh(c);  the MLP above reads h.

These actors keep state, so they are run through `RLPolicy` (`reset` per episode, `act` per
probe) or `MLPActor.start`/`step`.

`load_policy` reads the file with `np.load(allow_pickle=False)` and refuses (`PolicyFileError`)
anything but exactly this layout: unknown or missing keys, object arrays, wrong dtypes or
shapes, NaN/inf, another format tag or schema version, an observation scale that is not the
one its configuration implies, or content that does not match its stored SHA-256 digest (an
integrity check against corrupted or hand-edited files, not a signature).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from peg_env.config import PegInHoleConfig, build_config
from peg_env.npz_format import (
    ConfigMismatchError,
    NpzFileError,
    NpzLayout,
    check_config_hash,
    check_finite,
    content_sha256,
    json_field,
    read_npz,
    write_npz,
)
from peg_env.probe import gac_steady_force_n

FORMAT_TAG = "pih.learners.rl_policy.MLPActor"  # format tag: unchanged by the move
SCHEMA_VERSION = 1
ALGOS = ("sac", "ppo")
ACTIVATIONS = ("relu", "tanh", "identity")
OUTPUTS = {"sac": "tanh", "ppo": "clip"}
POLICY_FILE = "policy.npz"  # inside a run folder
MAX_LAYERS = 16

# Fixed keys: (dtype kind, ndim). Layers add W{i} (f, 2) and b{i} (f, 1), i < n_layers.
FIXED_LAYOUT: dict[str, tuple[str, int]] = {
    "format": ("U", 0),
    "schema_version": ("i", 0),
    "algo": ("U", 0),
    "activations_json": ("U", 0),
    "output": ("U", 0),
    "obs_scale": ("f", 1),
    "action_low_m": ("f", 1),
    "action_high_m": ("f", 1),
    "config_json": ("U", 0),
    "config_hash": ("U", 0),
    "metadata_json": ("U", 0),
    "content_sha256": ("U", 0),
}
# Optional keys of the actors with memory (see above).
OPTIONAL_LAYOUT: dict[str, tuple[str, int]] = {
    "history": ("i", 0),
    "lstm_W_ih": ("f", 2),
    "lstm_W_hh": ("f", 2),
    "lstm_b": ("f", 1),
}
LSTM_KEYS = ("lstm_W_ih", "lstm_W_hh", "lstm_b")


class PolicyFileError(NpzFileError):
    """An RL policy file is missing, unreadable, tampered with or of an unsupported layout."""


class PolicyConfigMismatchError(PolicyFileError, ConfigMismatchError):
    """The policy was trained under another configuration than the one it is asked to run in."""


def _layer_keys(names: set[str]) -> dict[str, tuple[str, int]]:
    """W{i} (f, 2) and b{i} (f, 1) for every layer the file's weight matrices announce."""
    n = sum(1 for key in names if key.startswith("W") and key[1:].isdigit())
    return {**{f"W{i}": ("f", 2) for i in range(n)}, **{f"b{i}": ("f", 1) for i in range(n)}}


LAYOUT = NpzLayout(kind="RL policy", keys=FIXED_LAYOUT, optional=OPTIONAL_LAYOUT,
                   format_tag=FORMAT_TAG,
                   schema_version=SCHEMA_VERSION, dynamic_keys=_layer_keys,
                   error=PolicyFileError, mismatch_error=PolicyConfigMismatchError)


def observation_scale(config: PegInHoleConfig) -> NDArray[np.float64]:
    """Constant divisors of each observation entry, from the physics rather than from data, so
    the normalisation is part of the policy file and never drifts with running statistics.

    - forces: the GAC's bounded contact force v(1-γ)/K_a (5 N by default; the converged Fz of a
      blocked probe, and more than any lateral force the probe sees);
    - moments: that force times the peg radius (0.05 N·m by default): the normal force acts
      within the peg's face, so its lever about the sensor axis is at most the radius (measured
      over probes at offsets up to 15 mm: |Mx|, |My| <= 0.035 N·m);
    - transient summary (`episode.observe_transient`): the same per wrench;
    - accumulated correction (`episode.observe_correction`): `episode.divergence_limit_m`,
      probe index: `episode.max_probes`.
    """
    force_n = gac_steady_force_n(config)
    wrench = [force_n] * 3 + [force_n * config.geometry.peg_radius_m] * 3
    scale = list(wrench)
    if config.episode.observe_transient:
        scale += wrench * config.probe.transient_segments
    if config.episode.observe_correction:
        scale += [config.episode.divergence_limit_m] * 2 + [float(config.episode.max_probes)]
    return np.asarray(scale, dtype=np.float64)


def action_bounds(config: PegInHoleConfig) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The env's action box (m): what the unit action [-1, 1] is rescaled to."""
    bound = config.episode.max_action_m
    return np.full(2, -bound), np.full(2, bound)


class HistoryBuffer:
    """The last `k` (observation, action) pairs as one flat vector, oldest first: each row the
    (scaled) observation and the unit action that led to it, the reset observation with a zero
    action, rows before the episode's start zero. Used by the training wrapper and by the
    numpy actor alike, so both build the same input."""

    def __init__(self, k: int, obs_dim: int, dtype: Any = np.float64) -> None:
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
            raise ValueError(f"history must be an integer >= 1, got {k!r}")
        self.k, self.obs_dim, self.dtype = int(k), int(obs_dim), dtype
        self.rows = np.zeros((self.k, self.obs_dim + 2), dtype=dtype)

    @property
    def size(self) -> int:
        return self.k * (self.obs_dim + 2)

    def reset(self, obs: Any) -> NDArray[Any]:
        self.rows[:] = 0
        return self.push(np.zeros(2), obs)

    def push(self, action: Any, obs: Any) -> NDArray[Any]:
        self.rows[:-1] = self.rows[1:]
        self.rows[-1, :self.obs_dim] = obs
        self.rows[-1, self.obs_dim:] = np.clip(np.asarray(action, dtype=np.float64), -1, 1)
        return self.rows.reshape(-1).copy()


def _sigmoid(x: NDArray[np.float64]) -> NDArray[np.float64]:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # = 1 / (1 + exp(-x)), without overflow


@dataclass
class MLPActor:
    """A deterministic MLP actor in numpy: `unit_action` in [-1, 1], `action_m` in metres.

    `weights[i]` has shape (out, in); `activations[i]` follows layer i (the last is
    "identity"); `output` squashes the last layer ("tanh" or "clip" to [-1, 1]). With memory,
    `history` (k pairs of observation and action as input) or `lstm` ((W_ih, W_hh, b) of one
    LSTM layer under the MLP): run those with `start` and `step` (or `RLPolicy`).
    """

    weights: list[NDArray[np.float64]]
    biases: list[NDArray[np.float64]]
    activations: list[str]
    output: str
    obs_scale: NDArray[np.float64]
    action_low_m: NDArray[np.float64]
    action_high_m: NDArray[np.float64]
    algo: str
    config: dict[str, Any]
    config_hash: str
    metadata: dict[str, Any] = field(default_factory=dict)
    history: int = 0
    lstm: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None = None

    @property
    def obs_dim(self) -> int:
        return int(self.obs_scale.shape[0])

    @property
    def memory(self) -> str:
        """none, correction (in the observation), stack (history) or lstm."""
        if self.lstm is not None:
            return "lstm"
        if self.history:
            return "stack"
        return "correction" if self.config.get("episode", {}).get("observe_correction") \
            else "none"

    @property
    def input_dim(self) -> int:
        """Width of the MLP's input: the observation, k pairs of it and an action, or the
        LSTM's hidden state."""
        if self.lstm is not None:
            return int(self.lstm[1].shape[1])
        return self.history * (self.obs_dim + 2) if self.history else self.obs_dim

    def head(self, x: Any) -> NDArray[np.float64]:
        """The MLP and the output squash on its input (already scaled features)."""
        x = np.asarray(x, dtype=np.float64)
        for w, b, act in zip(self.weights, self.biases, self.activations, strict=True):
            x = x @ w.T + b
            if act == "relu":
                x = np.maximum(x, 0.0)
            elif act == "tanh":
                x = np.tanh(x)
        return np.tanh(x) if self.output == "tanh" else np.clip(x, -1.0, 1.0)

    def _scaled(self, obs: Any) -> NDArray[np.float64]:
        x = np.asarray(obs, dtype=np.float64)
        if x.shape[-1:] != (self.obs_dim,) or x.ndim > 2:
            raise ValueError(f"the policy expects observations of {self.obs_dim} entries, got "
                             f"shape {x.shape}: was it trained with another observation "
                             "layout (observe_correction / observe_transient)?")
        return x / self.obs_scale

    def unit_action(self, obs: Any) -> NDArray[np.float64]:
        """Action in [-1, 1] for one observation (obs_dim,) or a batch (n, obs_dim), raw env
        units (N, N·m, ...): the scaling is applied here. Memoryless actors only."""
        if self.history or self.lstm is not None:
            raise ValueError(f"this actor has memory ({self.memory}): run it with start/step "
                             "or RLPolicy")
        return self.head(self._scaled(obs))

    def start(self) -> dict[str, Any]:
        """The state at an episode's start (empty history, zero LSTM state)."""
        if self.lstm is not None:
            hidden = self.lstm[1].shape[1]
            return {"h": np.zeros(hidden), "c": np.zeros(hidden), "first": True}
        if self.history:
            return {"buffer": HistoryBuffer(self.history, self.obs_dim), "last": np.zeros(2),
                    "first": True}
        return {"first": True}

    def step(self, state: dict[str, Any], obs: Any) -> NDArray[np.float64]:
        """Unit action for the episode's next observation (raw env units); updates `state`."""
        x = self._scaled(obs)
        if x.ndim != 1:
            raise ValueError("step takes one observation")
        if self.lstm is not None:
            w_ih, w_hh, b = self.lstm
            z = w_ih @ x + w_hh @ state["h"] + b
            i, f, g, o = np.split(z, 4)
            state["c"] = _sigmoid(f) * state["c"] + _sigmoid(i) * np.tanh(g)
            state["h"] = _sigmoid(o) * np.tanh(state["c"])
            a = self.head(state["h"])
        elif self.history:
            buffer = state["buffer"]
            features = buffer.reset(x) if state["first"] else buffer.push(state["last"], x)
            a = self.head(features)
            state["last"] = a
        else:
            a = self.head(x)
        state["first"] = False
        return a

    def to_metres(self, a: Any) -> NDArray[np.float64]:
        """A unit action as the env's correction (m), as `RescaleAction` maps it."""
        return self.action_low_m + (np.asarray(a) + 1.0) * 0.5 * (
            self.action_high_m - self.action_low_m)

    def action_m(self, obs: Any) -> NDArray[np.float64]:
        """The lateral correction in metres (the env's action), as `RescaleAction` maps it."""
        return self.to_metres(self.unit_action(obs))


class RLPolicy:
    """A trained RL agent behind the policy interface of `pih evaluate` (`reset`, `act`): the
    exported actor, deterministic, one probe per step; an actor with memory keeps its state
    over the episode (`reset` clears it)."""

    name = "rl"

    def __init__(self, actor: MLPActor) -> None:
        self.actor = actor
        self.state = actor.start()

    def reset(self) -> None:
        self.state = self.actor.start()

    def act(self, obs: NDArray[np.float32], info: dict[str, Any]) -> NDArray[np.float64]:
        return self.actor.to_metres(self.actor.step(self.state, obs))


# -- writing ---------------------------------------------------------------------------------

def _digest(arrays: dict[str, np.ndarray]) -> str:
    return content_sha256(arrays, skip=("content_sha256",))


def save_policy(actor: MLPActor, path: str | os.PathLike[str]) -> Path:
    """Write the actor as a pickle-free `.npz`, atomically."""
    if actor.algo not in ALGOS or actor.output != OUTPUTS[actor.algo]:
        raise ValueError(f"algo {actor.algo!r} with output {actor.output!r} is not exportable")
    arrays: dict[str, np.ndarray] = {
        "format": np.array(FORMAT_TAG),
        "schema_version": np.array(SCHEMA_VERSION, dtype=np.int64),
        "algo": np.array(actor.algo),
        "activations_json": np.array(json.dumps(list(actor.activations))),
        "output": np.array(actor.output),
        "obs_scale": np.asarray(actor.obs_scale, dtype=np.float64),
        "action_low_m": np.asarray(actor.action_low_m, dtype=np.float64),
        "action_high_m": np.asarray(actor.action_high_m, dtype=np.float64),
        "config_json": np.array(json.dumps(actor.config, sort_keys=True)),
        "config_hash": np.array(actor.config_hash),
        "metadata_json": np.array(json.dumps(actor.metadata, sort_keys=True)),
    }
    for i, (w, b) in enumerate(zip(actor.weights, actor.biases, strict=True)):
        arrays[f"W{i}"] = np.asarray(w, dtype=np.float64)
        arrays[f"b{i}"] = np.asarray(b, dtype=np.float64)
    if actor.history and actor.lstm is not None:
        raise ValueError("an actor has either a history or an LSTM, not both")
    if actor.history:
        arrays["history"] = np.array(int(actor.history), dtype=np.int64)
    if actor.lstm is not None:
        for key, value in zip(LSTM_KEYS, actor.lstm, strict=True):
            arrays[key] = np.asarray(value, dtype=np.float64)
    arrays["content_sha256"] = np.array(_digest(arrays))
    return write_npz(path, arrays, compressed=True)


# -- reading ---------------------------------------------------------------------------------

def resolve_policy_path(path: str | os.PathLike[str]) -> Path:
    """A run folder (its `policy.npz`) or the file itself."""
    path = Path(path)
    return path / POLICY_FILE if path.is_dir() else path


def is_rl_policy(path: str | os.PathLike[str]) -> bool:
    """Whether `path` is a run folder of `pih train-rl` or an `.npz` carrying this format's
    tag (a quick look that never unpickles; `load_policy` does the checking)."""
    path = Path(path)
    if path.is_dir():
        return True
    try:
        with np.load(path, allow_pickle=False) as npz:
            return "format" in npz.files and str(npz["format"][()]) == FORMAT_TAG
    except Exception:  # not an npz, a bare array, an object array: not ours
        return False


def _read_arrays(path: Path) -> dict[str, np.ndarray]:
    hint = " (a run folder of pih train-rl holds one once a checkpoint is written)" \
        if path.name == POLICY_FILE else ""
    if not path.is_file():
        raise PolicyFileError(f"{path}: no such RL policy file{hint}")
    return read_npz(path, LAYOUT)


def _json(arrays: dict[str, np.ndarray], key: str, path: Path, kind: type) -> Any:
    return json_field(arrays, key, path, LAYOUT, kind)


def _check_layout(arrays: dict[str, np.ndarray], path: Path) -> int:
    """What `read_npz` leaves to this file type: the layer count, finite numbers, the
    digest; returns the number of layers."""
    n = sum(1 for key in arrays if key.startswith("W") and key[1:].isdigit())
    if not 1 <= n <= MAX_LAYERS:
        raise PolicyFileError(f"{path}: {n} weight matrices; expected 1 to {MAX_LAYERS}")
    check_finite(arrays, path, LAYOUT)
    if str(arrays["content_sha256"][()]) != _digest(arrays):
        raise PolicyFileError(f"{path}: content does not match its SHA-256 digest (the file "
                              "was modified or corrupted after export); refusing to load it")
    return n


def _memory(arrays: dict[str, np.ndarray], path: Path
            ) -> tuple[int, tuple[NDArray[np.float64], ...] | None]:
    """The optional memory keys: (history k or 0, LSTM weights or None)."""
    history = int(arrays["history"][()]) if "history" in arrays else 0
    present = [key for key in LSTM_KEYS if key in arrays]
    if present and len(present) != len(LSTM_KEYS):
        raise PolicyFileError(f"{path}: LSTM keys {present}; expected all of {list(LSTM_KEYS)}")
    if "history" in arrays and not 1 <= history <= 64:
        raise PolicyFileError(f"{path}: history {history}; expected 1 to 64")
    if history and present:
        raise PolicyFileError(f"{path}: a history and an LSTM; an actor has one memory")
    lstm = tuple(arrays[key].astype(np.float64) for key in LSTM_KEYS) if present else None
    return history, lstm


def config_differences(a: dict[str, Any], b: dict[str, Any],
                       skip: tuple[str, ...] = ("sensor", "approach")) -> list[str]:
    """'section.key: A in training, B here' for every key that differs between two config
    dicts, by default in the sections `config_hash` covers (not sensor, not approach)."""
    out = []
    for section in sorted((set(a) | set(b)) - set(skip)):
        sa, sb = a.get(section, {}), b.get(section, {})
        for k in sorted(set(sa) | set(sb)):
            if sa.get(k) != sb.get(k):
                out.append(f"{section}.{k}: {sa.get(k)!r} in training, {sb.get(k)!r} here")
    return out


def load_policy(path: str | os.PathLike[str], expected_config_hash: str | None = None,
                force: bool = False, config: PegInHoleConfig | None = None) -> MLPActor:
    """Load and check an exported actor (a run folder or its `policy.npz`). With
    `expected_config_hash` (or `config`), refuse one trained under another configuration
    unless `force`; the message names the keys that differ when `config` is given."""
    path = resolve_policy_path(path)
    arrays = _read_arrays(path)
    n = _check_layout(arrays, path)
    history, lstm = _memory(arrays, path)
    algo = str(arrays["algo"][()])
    output = str(arrays["output"][()])
    if algo not in ALGOS or output != OUTPUTS[algo]:
        raise PolicyFileError(f"{path}: algo {algo!r} with output {output!r}; expected one of "
                              f"{OUTPUTS}")
    activations = _json(arrays, "activations_json", path, list)
    if len(activations) != n or any(a not in ACTIVATIONS for a in activations) \
            or activations[-1] != "identity":
        raise PolicyFileError(f"{path}: activations {activations!r} do not match {n} layers "
                              f"(each one of {ACTIVATIONS}, the last 'identity')")
    weights = [arrays[f"W{i}"].astype(np.float64) for i in range(n)]
    biases = [arrays[f"b{i}"].astype(np.float64) for i in range(n)]
    obs_scale = arrays["obs_scale"].astype(np.float64)
    low, high = arrays["action_low_m"].astype(np.float64), arrays["action_high_m"].astype(
        np.float64)
    width = obs_scale.shape[0]
    if lstm is not None:
        w_ih, w_hh, b_lstm = lstm
        hidden = w_hh.shape[1]
        if w_ih.shape != (4 * hidden, width) or w_hh.shape != (4 * hidden, hidden) \
                or b_lstm.shape != (4 * hidden,):
            raise PolicyFileError(f"{path}: LSTM weights {w_ih.shape} / {w_hh.shape} / "
                                  f"{b_lstm.shape} do not make one LSTM layer on {width} inputs")
        width = hidden
    elif history:
        width = history * (width + 2)
    for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
        if w.shape[1] != width or b.shape != (w.shape[0],):
            raise PolicyFileError(f"{path}: layer {i} has W {w.shape} and b {b.shape}, "
                                  f"expected ({b.shape[0]}, {width}) after {width} inputs")
        width = w.shape[0]
    if width != 2 or low.shape != (2,) or high.shape != (2,) or not np.all(high > low):
        raise PolicyFileError(f"{path}: the actor must output 2 actions within bounds "
                              f"low < high, got {width} outputs, bounds {low} / {high}")
    if not np.all(obs_scale > 0):
        raise PolicyFileError(f"{path}: obs_scale must be positive")
    config_dict = _json(arrays, "config_json", path, dict)
    try:
        trained = build_config(config_dict)
    except ValueError as exc:
        raise PolicyFileError(f"{path}: stored configuration is invalid ({exc})") from exc
    config_hash = str(arrays["config_hash"][()])
    if trained.config_hash() != config_hash:
        raise PolicyFileError(f"{path}: config_hash {config_hash} is not the hash of its "
                              f"stored configuration ({trained.config_hash()})")
    implied = observation_scale(trained)
    if obs_scale.shape != implied.shape or not np.allclose(obs_scale, implied, rtol=1e-12,
                                                            atol=0):
        raise PolicyFileError(f"{path}: obs_scale is not the fixed scale its configuration "
                              "implies (observation_scale)")
    actor = MLPActor(weights, biases, list(activations), output, obs_scale, low, high, algo,
                     config_dict, config_hash, _json(arrays, "metadata_json", path, dict),
                     history, lstm)
    expected = config.config_hash() if config is not None else expected_config_hash
    differs = (config_differences(config_dict, config.to_dict())
               if config is not None and expected != config_hash else [])
    check_config_hash(path, LAYOUT, config_hash, expected, force, differs,
                      hint="evaluate under the training configuration (e.g. --set model=fast)")
    return actor


def policy_sha256(path: str | os.PathLike[str]) -> str:
    """The stored content digest of a policy file (identifies a checkpoint's weights)."""
    arrays = _read_arrays(resolve_policy_path(path))
    _check_layout(arrays, resolve_policy_path(path))
    return str(arrays["content_sha256"][()])
