"""Issue 23: the RL agents with memory (observe_correction, a (wrench, action) history stack,
RecurrentPPO's LSTM), their numpy export, the SAC diagnostics and the Optuna search. Tiny
budgets: what is checked is the machinery, not learning."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3", reason="needs the [rl] extra: pip install -e '.[rl]'")
pytest.importorskip("torch", reason="needs the [rl] extra: pip install -e '.[rl]'")

from learners.evaluation.evaluate import evaluate_policies  # noqa: E402
from learners.models.rl import (  # noqa: E402
    ADDED_HYPERPARAMETERS,
    HistoryStack,
    RLError,
    RLSettings,
    read_run,
    replay_returns,
    train_rl,
    training_config,
    wrap_for_training,
)
from learners.models.rl_policy import (  # noqa: E402
    HistoryBuffer,
    RLPolicy,
    load_policy,
    observation_scale,
    policy_sha256,
)
from peg_env.env import PegInHoleEnv  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TASK = training_config().replace(stop_rule="contact_time", contact_time_s=0.02)
TINY_SAC = {"net_arch": [16, 16], "learning_starts": 10, "batch_size": 16,
            "updates_per_probe": 1}
TINY_PPO = {"net_arch": [16], "rollout_probes": 20, "batch_size": 10, "n_epochs": 2}


# -- the history stack -------------------------------------------------------------------------

def test_history_stack_shape_padding_and_reset() -> None:
    k = 3
    env = HistoryStack(wrap_for_training(PegInHoleEnv(TASK)), k)
    assert env.observation_space.shape == (k * 8,)
    obs, _ = env.reset(seed=0, options={"offset": (0.006, -0.004)})
    rows = obs.reshape(k, 8)
    assert obs.dtype == np.float32
    assert np.all(rows[:-1] == 0), "rows before the episode's start are zero"
    assert np.all(rows[-1, 6:] == 0), "the reset observation comes with a zero action"
    first = rows[-1, :6].copy()
    actions = [np.array([-0.1, 0.2], np.float32), np.array([0.05, -0.05], np.float32),
               np.array([-0.2, 0.1], np.float32)]
    seen = [first]
    for i, a in enumerate(actions):
        obs, *_ = env.step(a)
        rows = obs.reshape(k, 8)
        assert np.allclose(rows[-1, 6:], a), "the newest row: the action that led to it"
        seen.append(rows[-1, :6].copy())
        if i == 0:
            assert np.all(rows[0] == 0)
            assert np.array_equal(rows[1, :6], first) and np.all(rows[1, 6:] == 0)
    # after k steps the reset row has dropped out; oldest first
    assert np.allclose(rows[:, 6:], np.stack(actions))
    assert np.array_equal(rows[:, :6], np.stack(seen[1:]))
    obs, _ = env.reset(seed=1, options={"offset": (0.0, 0.005)})
    rows = obs.reshape(k, 8)
    assert np.all(rows[:-1] == 0) and np.all(rows[-1, 6:] == 0), "reset clears the history"
    with pytest.raises(ValueError, match="history must be an integer >= 1"):
        HistoryBuffer(0, 6)


def test_numpy_history_buffer_is_what_the_wrapper_builds() -> None:
    buffer = HistoryBuffer(2, 3)
    assert np.array_equal(buffer.reset([1.0, 2.0, 3.0]), [0, 0, 0, 0, 0, 1, 2, 3, 0, 0])
    assert np.array_equal(buffer.push([0.5, 2.0], [4, 5, 6]),
                          [1, 2, 3, 0, 0, 4, 5, 6, 0.5, 1.0])  # actions clipped to [-1, 1]


def test_max_probes_terminal_turns_the_budget_end_into_a_terminal_state() -> None:
    from learners.models.rl import MaxProbesTerminal

    config = TASK.replace(max_probes=2)
    for wrap, expected in ((False, (False, True)), (True, (True, False))):
        env = wrap_for_training(PegInHoleEnv(config))
        env = MaxProbesTerminal(env) if wrap else env
        env.reset(seed=0, options={"offset": (0.008, 0.0)})
        env.step(np.zeros(2, np.float32))
        _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        assert info["failure"] == "max_probes" and (terminated, truncated) == expected


# -- the accumulated correction ----------------------------------------------------------------

def test_observe_correction_is_the_sum_of_the_applied_actions() -> None:
    config = TASK.replace(observe_correction=True)
    env = PegInHoleEnv(config)
    assert env.observation_space.shape == (9,)
    obs, _ = env.reset(seed=0, options={"offset": (0.009, 0.009)})
    assert np.all(obs[6:] == 0), "no correction and no probe before the first step"
    actions = np.array([[-0.002, 0.001], [0.003, -0.0015], [-0.001, -0.002], [0.0005, 0.002]])
    for n, a in enumerate(actions, start=1):
        obs, _, terminated, truncated, info = env.step(a)
        assert not (terminated or truncated), info
        assert np.allclose(obs[6:8], actions[:n].sum(axis=0), atol=1e-7)  # float32
        assert obs[8] == n == info["probes"]
    assert np.allclose(observation_scale(config)[6:], [0.015, 0.015, 10])
    env.close()


def test_memory_correction_turns_the_observation_on(tmp_path) -> None:
    run = train_rl(tmp_path / "corr", 20, RLSettings("sac", 0, 1, 20, TINY_SAC,
                                                     memory="correction"), TASK)
    assert run.config.episode.observe_correction
    assert run.state["settings"]["memory"] == "correction"
    actor = load_policy(run.path)
    assert actor.memory == "correction" and actor.obs_dim == 9


def test_memory_settings_are_checked() -> None:
    with pytest.raises(RLError, match="memory must be one of"):
        RLSettings("sac", memory="gru").check(20)
    with pytest.raises(RLError, match="use it with algo ppo"):
        RLSettings("sac", memory="lstm").check(20)
    with pytest.raises(RLError, match="history must be an integer from 1 to 64"):
        RLSettings("sac", memory="stack", history=0).check(20)
    memoryless = RLSettings("sac").to_dict()
    assert "memory" not in memoryless and "history" not in memoryless  # as before issue 23


# -- exports and resuming with memory ----------------------------------------------------------

@pytest.mark.parametrize("algo, memory, hp", [("sac", "stack", TINY_SAC),
                                              ("ppo", "lstm", {**TINY_PPO,
                                                               "lstm_hidden_size": 8})])
def test_memory_runs_resume_bit_identically_and_export_what_sb3_predicts(
        tmp_path, algo, memory, hp) -> None:
    settings = RLSettings(algo, 1, 1, 20, hp, memory=memory, history=3)
    straight = train_rl(tmp_path / "straight", 40, settings, TASK)
    train_rl(tmp_path / "resumed", 20, settings, TASK)
    resumed = train_rl(tmp_path / "resumed", 40, settings, TASK)
    assert resumed.state["history"][1]["loaded_checkpoint"] == "checkpoints/00000020"
    assert policy_sha256(resumed.policy_path) == policy_sha256(straight.policy_path)

    actor = load_policy(straight.path)
    assert actor.memory == memory
    scale = observation_scale(TASK)
    raw = np.random.default_rng(3).uniform(-1.5, 1.5, (8, 6)) * scale
    if memory == "lstm":
        from sb3_contrib import RecurrentPPO

        model = RecurrentPPO.load(straight.path / straight.state["checkpoint"] / "model.zip",
                                  device="cpu")
        state, expected = None, []
        for i, o in enumerate(raw):
            a, state = model.predict((o / scale).astype(np.float32)[None], state=state,
                                     episode_start=np.array([i == 0]), deterministic=True)
            expected.append(a[0])
    else:
        from stable_baselines3 import SAC

        model = SAC.load(straight.path / straight.state["checkpoint"] / "model.zip",
                         device="cpu")
        buffer, expected, last = HistoryBuffer(3, 6, np.float32), [], np.zeros(2)
        for i, o in enumerate(raw):
            x = (o / scale).astype(np.float32)
            features = buffer.reset(x) if i == 0 else buffer.push(last, x)
            last = model.predict(features[None], deterministic=True)[0][0]
            expected.append(last)
    state = actor.start()
    got = [actor.step(state, o) for o in raw]
    assert np.max(np.abs(np.array(got) - np.array(expected))) < 1e-5
    with pytest.raises(ValueError, match="has memory"):
        actor.unit_action(raw[0])


def test_recurrent_policy_evaluates_deterministically(tmp_path) -> None:
    settings = RLSettings("ppo", 0, 1, 20, {**TINY_PPO, "lstm_hidden_size": 8}, memory="lstm")
    run = train_rl(tmp_path / "lstm", 20, settings, TASK)
    got = [evaluate_policies(TASK, ["rl"], episodes=3, seed=1000, model_path=run.path,
                             workers=1, results=tmp_path / f"e{i}").records for i in range(2)]
    assert got[0] == got[1]
    policy = RLPolicy(load_policy(run.path))
    env = PegInHoleEnv(TASK)
    obs, _ = env.reset(seed=0, options={"offset": (0.003, 0.003)})
    first = [policy.act(obs, {}) for _ in range(2)]  # the state moves on without a reset
    policy.reset()
    assert np.array_equal(policy.act(obs, {}), first[0])
    env.close()


def test_a_run_from_before_an_added_config_key_continues(tmp_path) -> None:
    settings = RLSettings("sac", 0, 1, 20, TINY_SAC)
    run = train_rl(tmp_path / "old", 20, settings, TASK)
    state = json.loads((run.path / "state.json").read_text())
    for key in ("tilt_action", "max_tilt_rad"):  # as written before issue 20 added them
        del state["config"]["episode"][key]
    (run.path / "state.json").write_text(json.dumps(state))
    assert train_rl(tmp_path / "old", 40, settings, TASK).probes_done == 40
    state = json.loads((run.path / "state.json").read_text())
    state["config"]["episode"]["max_probes"] = 7  # a key that differs still refuses
    (run.path / "state.json").write_text(json.dumps(state))
    with pytest.raises(RLError, match="max_probes"):
        train_rl(tmp_path / "old", 60, settings, TASK)


def test_a_run_from_before_the_added_hyperparameters_continues(tmp_path) -> None:
    settings = RLSettings("sac", 0, 1, 20, TINY_SAC)
    run = train_rl(tmp_path / "old", 20, settings, TASK)
    state = json.loads((run.path / "state.json").read_text())
    for key in ADDED_HYPERPARAMETERS["sac"]:
        del state["settings"]["hyperparameters"][key]  # as committed before issue 23
    (run.path / "state.json").write_text(json.dumps(state))
    assert train_rl(tmp_path / "old", 40, settings, TASK).probes_done == 40


# -- SAC diagnostics ---------------------------------------------------------------------------

def test_replay_returns_follow_episodes_and_cuts() -> None:
    obs = np.array([[0.0], [1.0], [2.0], [5.0], [6.0], [7.0]])
    nxt = np.array([[1.0], [2.0], [3.0], [6.0], [9.0], [8.0]])  # row 4 -> 5: a cut
    rewards = np.array([-0.01, -0.01, 0.99, -0.01, -0.01, -0.01])
    dones = np.array([0, 0, 1, 0, 0, 0])
    g, ok, trunc = replay_returns(obs, nxt, rewards, dones, np.zeros(6), 0.5)
    assert np.allclose(g[:3], [-0.01 + 0.5 * (-0.01 + 0.5 * 0.99), -0.01 + 0.5 * 0.99, 0.99])
    assert list(ok) == [True, True, True, False, False, False] and not trunc.any()


def test_sac_diagnostics_file_has_the_expected_fields(tmp_path) -> None:
    run = train_rl(tmp_path / "sac", 40, RLSettings("sac", 0, 1, 20, TINY_SAC), TASK)
    files = sorted((run.path / "diagnostics").glob("diag_*.json"))
    assert [f.name for f in files] == ["diag_00000020.json", "diag_00000040.json"]
    d = json.loads(files[-1].read_text())
    assert d["probes"] == 40 and d["reward_scale"] == 1.0 and d["target_entropy"] == -2.0
    assert 0 < d["ent_coef"] <= 1.0
    for part in ("all", "recent", "terminal", "truncated"):
        assert "n" in d["q_replay"][part]
    assert {"q_mean", "return_mean", "bias_mean", "abs_error_mean", "corr"} <= set(
        d["q_replay"]["all"])
    assert d["q_replay"]["all"]["n"] > 0
    assert len(d["q_start"]["q_deterministic"]) == 1
    assert {"log_std_mean", "deterministic_abs_mean", "deterministic_at_bound_share"} <= set(
        d["actor"])
    assert d["buffer"]["all"]["transitions"] == 40
    assert d["buffer"]["recent"]["transitions"] == 20
    assert {"episodes_ended", "success_share_of_ended", "terminal_failure_share_of_ended",
            "truncated_share_of_ended", "action_at_bound_share"} <= set(d["buffer"]["recent"])
    from learners.studies.rl_study import read_diagnostics

    assert [x["probes"] for x in read_diagnostics(run.path)] == [20, 40]


def test_ppo_diagnostics_read_the_gaussian_and_its_start_follows_log_std_init(tmp_path) -> None:
    from learners.studies.rl_study import read_diagnostics

    default = train_rl(tmp_path / "ppo", 40, RLSettings("ppo", 0, 1, 20, TINY_PPO), TASK)
    narrow = train_rl(tmp_path / "narrow", 20, RLSettings(
        "ppo", 0, 1, 20, {**TINY_PPO, "log_std_init": -2.0}), TASK)
    d = read_diagnostics(default.path)
    assert [x["probes"] for x in d] == [20, 40] and d[-1]["algo"] == "ppo"
    # two epochs of a 20-probe rollout barely move the log-std from where it starts
    assert np.allclose(d[0]["actor"]["std"], 1.0, atol=0.05)
    assert np.allclose(read_diagnostics(narrow.path)[0]["actor"]["std"], np.exp(-2.0),
                       atol=0.01)
    assert d[-1]["rollout"]["probes"] == 20
    assert 0.0 <= d[-1]["actor"]["mean_outside_box_share"] <= 1.0
    assert d[-1]["actor"]["mean_abs_p90"] >= 0.0 and "approx_kl" in d[-1]["train"]


# -- the search --------------------------------------------------------------------------------

def test_search_writes_trials_and_resumes(tmp_path) -> None:
    pytest.importorskip("optuna", reason="needs optuna (the [rl] extra)")
    import optuna

    from learners.studies import rl_search

    kwargs: dict[str, Any] = {"algo": "sac", "probes": 20, "episodes": 1, "config": TASK,
                              "log": lambda _: None}
    straight = rl_search.run_search(tmp_path / "straight", trials=2, **kwargs)
    assert straight["finished"] == 2 and straight["best"] is not None

    out = tmp_path / "resumed"
    rl_search.run_search(out, trials=1, **kwargs)
    folder = out / "sac"
    study = optuna.load_study(study_name="sac", storage=rl_search._storage(folder))
    study.sampler = rl_search._sampler(0, 1)  # what the killed process had asked
    asked = study.ask(rl_search.distributions(rl_search.space_for("sac", "none")))
    assert asked.number == 1
    resumed = rl_search.run_search(out, trials=2, command="pih rl-search --algo sac (test)",
                                   **kwargs)
    assert [t["state"] for t in resumed["trials"]] == ["COMPLETE", "COMPLETE"]
    assert [t["params"] for t in resumed["trials"]] == [t["params"] for t in straight["trials"]]
    assert [t["value"] for t in resumed["trials"]] == [t["value"] for t in straight["trials"]]
    assert read_run(folder / "trials" / "trial-0001" / "run").probes_done == 20

    paths = rl_search.write_search_report(out, tmp_path / "results", target=3,
                                          command="pih rl-search (test)")
    saved = json.loads(paths["json"].read_text())
    assert len(saved["methods"]["sac"]["trials"]) == 2
    assert saved["winners"]["sac"] == resumed["best"]["hyperparameters"]
    assert "learning_rate" in saved["space"]["sac"]
    md = paths["md"].read_text()
    assert "2 of 3 trials done (partial" in md and "| 0" in md
    # each method's section names the command that searched it (the last command run only
    # names the last method's)
    assert "Command: `pih rl-search --algo sac (test)`" in md
    assert saved["methods"]["sac"]["command"] == "pih rl-search --algo sac (test)"
    # a report from a folder without that search (another machine's) keeps the earlier one
    other = tmp_path / "other"
    rl_search.run_search(other, trials=1, **{**kwargs, "memory": "correction"})
    merged = json.loads(rl_search.write_search_report(other, tmp_path / "results",
                                                      target=3)["json"].read_text())
    assert sorted(merged["methods"]) == ["sac", "sac-correction"]
    assert merged["methods"]["sac"] == saved["methods"]["sac"]
    with pytest.raises(rl_search.SearchError, match="no search of"):
        rl_search.write_search_report(other, tmp_path / "results", methods=["ppo-lstm"])
    # on a machine without the folder, the search continues from the report's finished
    # trials and asks what the search continued in its own folder asks
    fresh = rl_search.run_search(tmp_path / "fresh", trials=3, results=tmp_path / "results",
                                 **kwargs)
    continued = rl_search.run_search(out, trials=3, **kwargs)
    assert [t["params"] for t in fresh["trials"]] == [t["params"] for t in continued["trials"]]
    assert [t["value"] for t in fresh["trials"]] == [t["value"] for t in continued["trials"]]
    assert fresh["trials"][0]["successes"] == continued["trials"][0]["successes"]
    with pytest.raises(rl_search.SearchError, match="with other settings"):
        rl_search.run_search(tmp_path / "fresh-other", trials=3, results=tmp_path / "results",
                             **{**kwargs, "eval_seed": 7})
    with pytest.raises(rl_search.SearchError, match="searched with other probes"):
        rl_search.run_search(out, trials=2, **{**kwargs, "probes": 40})
    with pytest.raises(rl_search.SearchError, match="multiple of 1000"):
        rl_search.check_search("ppo", "none", 500, 2, 1)


def test_optional_dimensions_join_only_when_asked_and_the_committed_spaces_stand() -> None:
    from learners.studies import rl_search

    plain = rl_search.space_for("ppo", "none")
    assert "log_std_init" not in plain
    wider = rl_search.space_for("ppo", "none", ["log_std_init"])
    assert wider == {**plain, "log_std_init": ("float", -3.0, 0.0)}
    assert rl_search.hyperparameters({"log_std_init": -2.0, "net_width": 64}) == {
        "log_std_init": -2.0, "net_arch": [64, 64]}
    with pytest.raises(rl_search.SearchError, match="sac cannot also search log_std_init"):
        rl_search.check_search("sac", "none", 20, 1, 1, ["log_std_init"])
    # every committed search was run in the space its command asks today (so it reruns)
    committed = json.loads((ROOT / "results" / "rl_search.json").read_text())
    for method, summary in committed["methods"].items():
        settings = summary["settings"]
        space = rl_search.space_for(settings["algo"], settings["memory"])
        assert json.loads(json.dumps(space)) == settings["space"], method


def test_rl_search_cli_help_names_the_options() -> None:
    from typer.testing import CliRunner

    from cli import app

    out = CliRunner().invoke(app, ["rl-search", "--help"], terminal_width=200).output
    for option in ("--algo", "--memory", "--trials", "--probes", "--episodes", "--eval-seed",
                   "--also-search"):
        assert option in out
    assert "lstm" in CliRunner().invoke(app, ["train-rl", "--help"]).output
    assert "--tuned" in CliRunner().invoke(app, ["rl-study", "--help"]).output


def test_study_folder_names_keep_the_memoryless_runs(tmp_path: Path) -> None:
    from learners.studies.rl_study import method_name, run_folder, study_methods

    assert run_folder(tmp_path, "sac", 0).name == "sac-seed0"
    assert run_folder(tmp_path, "sac", 0, "stack", 4).name == "sac-stack4-seed0"
    assert method_name("ppo", "lstm") == "ppo-lstm"
    assert study_methods(["sac", "ppo"], ["none", "lstm"]) == [
        ("sac", "none"), ("ppo", "none"), ("ppo", "lstm")]
