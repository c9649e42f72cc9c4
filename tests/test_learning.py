"""Training side: HER relabelling correctness, export round trip, training smoke run and
resume, evaluation."""

from __future__ import annotations

import copy
import json
import signal
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import yaml

import ctr_core
from ctr_core.curriculum import GoalTolerance
from ctr_core.learning import GoalErrorExtractor, training_envs
from ctr_core.observation import InputScaling, policy_input
from ctr_core.reward import TOLERANCE_INDEX
from ctr_core.robot import Robot
from ctr_core.runtime import PolicyLoadError, PolicyRuntime
from ctr_training import train
from ctr_training.config import load_config
from ctr_training.export import export, load_model
from ctr_training.export import main as export_main

ROOT = Path(__file__).resolve().parents[1]

SMOKE_CONFIG = {
    "name": "smoke",
    "total_steps": 600,
    "seed": 3,
    "max_episode_steps": 40,
    "checkpoint_every": 300,
    "env": {"representation": "egocentric", "curriculum": "linear",
            "curriculum_steps": 2000, "substeps": 1},
    "algo": {"n_envs": 2, "learning_starts": 100, "batch_size": 32, "buffer_size": 5000,
             "net_arch": [32, 32]},
    "eval": {"every_steps": 300, "episodes": 2},
}


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("runs")
    config_path = folder / "smoke.yaml"
    config_path.write_text(yaml.safe_dump(SMOKE_CONFIG))
    out = folder / "smoke"
    assert train.main(["--config", str(config_path), "--out", str(out), "--no-progress"]) == 0
    return out


def test_training_writes_model_summary_eval_and_checkpoint(smoke_run: Path) -> None:
    summary = json.loads((smoke_run / "summary.json").read_text())
    assert summary["steps"] == 600 and summary["wall_s"] > 0 and summary["steps_per_s"] > 0
    assert summary["config_sha256"] == load_config(smoke_run / "config.yaml").sha256()
    assert (smoke_run / "model.zip").is_file()
    rows = (smoke_run / "eval.csv").read_text().strip().splitlines()
    assert rows[0].startswith("step,protocol,episodes,mean_error_mm,") and len(rows) == 3
    # The curves give success at the final tolerance and at the one in force at each step.
    import csv

    schedule = GoalTolerance("linear", 0.020, 0.001, 2000)
    for row in csv.DictReader(rows):
        assert float(row["tolerance_in_force_mm"]) == pytest.approx(
            schedule(int(row["step"])) * 1e3)
        assert float(row["success_rate_at_tolerance"]) >= float(row["success_rate"])
    assert (smoke_run / "checkpoints" / "replay_buffer.pkl").is_file()
    assert json.loads((smoke_run / "checkpoints" / "meta.json").read_text())["steps"] == 600
    assert list((smoke_run / "logs").glob("events.out.tfevents.*"))
    assert (smoke_run / "logs" / "progress.csv").is_file()


def test_best_policy_is_the_lowest_mean_error_evaluation_and_loads(smoke_run: Path) -> None:
    import csv

    rows = list(csv.DictReader((smoke_run / "eval.csv").open()))
    best = min(rows, key=lambda row: float(row["mean_error_mm"]))
    metadata = json.loads((smoke_run / "best_policy" / "policy.json").read_text())
    assert metadata["source"]["steps"] == int(best["step"])
    assert metadata["source"]["evaluation"]["mean_error_mm"] == pytest.approx(
        float(best["mean_error_mm"]))
    runtime = PolicyRuntime.load(smoke_run / "best_policy",
                                 robot_digest=ctr_core.load_robot().description.digest())
    assert runtime.representation == "egocentric"


def test_best_policy_keeper_replaces_only_a_worse_policy(smoke_run: Path,
                                                         tmp_path: Path) -> None:
    import shutil

    from ctr_core.runtime import mlp_actions

    folder = tmp_path / "run" / "best_policy"
    shutil.copytree(smoke_run / "best_policy", folder)
    config = load_config(smoke_run / "config.yaml")
    keeper = train.BestPolicyKeeper(folder, config)  # a resumed run: the policy there to beat
    before = json.loads((folder / "policy.json").read_text())["source"]
    assert keeper.best_mean_error_mm == before["evaluation"]["mean_error_mm"]
    runtime = PolicyRuntime.load(folder)
    layers, scaling = runtime.layers, runtime.scaling
    worse = {"mean_error_mm": before["evaluation"]["mean_error_mm"] + 1.0, "success_rate": 0.0}
    keeper(10_000, worse, [(w * 0.5, b) for w, b in layers], scaling)
    assert json.loads((folder / "policy.json").read_text())["source"] == before
    better = {"mean_error_mm": before["evaluation"]["mean_error_mm"] - 1.0, "success_rate": 1.0}
    halved = [(w * 0.5, b * 0.5) for w, b in layers]
    keeper(20_000, better, halved, scaling)
    after = PolicyRuntime.load(folder)
    assert json.loads((folder / "policy.json").read_text())["source"]["steps"] == 20_000
    observation = {"observation": np.zeros(10, dtype=np.float32),
                   "achieved_goal": np.array([0.01, 0.0, 0.2], dtype=np.float32),
                   "desired_goal": np.array([0.0, 0.0, 0.2], dtype=np.float32)}
    np.testing.assert_allclose(after.act(observation), mlp_actions(halved, scaling, observation),
                               atol=1e-6)
    assert not folder.with_name("best_policy.tmp").exists()


def test_resume_continues_from_checkpoint(smoke_run: Path, tmp_path: Path) -> None:
    import shutil

    resumed = tmp_path / "resumed"
    shutil.copytree(smoke_run, resumed)
    assert train.main(["--resume", str(resumed), "--steps", "800", "--no-progress"]) == 0
    summary = json.loads((resumed / "summary.json").read_text())
    assert summary["steps"] == 800
    # The resumed run's wall time goes on from its checkpoint's.
    before = json.loads((smoke_run / "checkpoints" / "meta.json").read_text())["wall_s"]
    assert summary["wall_s"] > before
    with pytest.raises(SystemExit):
        train.main(["--config", str(smoke_run / "config.yaml"), "--out", str(smoke_run),
                    "--no-progress"])


def test_init_from_fine_tunes_from_the_source_networks_and_buffer(smoke_run: Path,
                                                                  tmp_path: Path) -> None:
    from stable_baselines3.common.save_util import load_from_pkl, load_from_zip_file

    fine = copy.deepcopy(SMOKE_CONFIG)
    fine.update(name="fine", total_steps=100, checkpoint_every=100, fine_tunes="smoke")
    # No gradient step before the end: the networks must be the source's, unchanged.
    fine["env"]["curriculum"] = "constant"
    fine["algo"].update(learning_rate=1.0e-4, learning_starts=10_000)
    path = tmp_path / "fine.yaml"
    path.write_text(yaml.safe_dump(fine))
    out = tmp_path / "fine"
    assert train.main(["--config", str(path), "--init-from", str(smoke_run), "--init-buffer",
                       "--out", str(out), "--no-progress"]) == 0
    _, source_params, _ = load_from_zip_file(smoke_run / "checkpoints" / "model.zip")
    _, params, _ = load_from_zip_file(out / "model.zip")
    for name, tensor in source_params["policy"].items():
        assert th.equal(tensor, params["policy"][name]), name
    origin = json.loads((out / "init_from.json").read_text())
    assert origin["steps"] == 600 and origin["replay_buffer"] and origin["seed"] == 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 100 and summary["init_from"] == origin
    source_buffer = load_from_pkl(smoke_run / "checkpoints" / "replay_buffer.pkl")
    buffer = load_from_pkl(out / "checkpoints" / "replay_buffer.pkl")
    # The source's transitions, then the new ones (100 steps over 2 envs; loading ends the
    # source's last, unfinished episode, so a row or so of it may be rewritten).
    assert source_buffer.size() + 100 // 2 - 5 <= buffer.size() <= source_buffer.size() + 50
    kept = source_buffer.size() - 40
    for key in ("observation", "achieved_goal", "desired_goal"):
        np.testing.assert_array_equal(buffer.observations[key][:kept],
                                      source_buffer.observations[key][:kept])
    assert export(out / "model.zip", tmp_path / "policy").is_file()
    exported = json.loads((tmp_path / "policy" / "policy.json").read_text())
    assert exported["source"]["init_from"] == origin
    assert load_config(out / "config.yaml").algo["learning_rate"] == 1.0e-4
    assert exported["source"]["config_sha256"] == load_config(out / "config.yaml").sha256()
    assert len(exported["source"]["git_commit"]) == 40

    # Networks of another shape, a buffer made under other noise, a source run of another
    # config, or both flags at once: a clear refusal and no run folder.
    for key, value, flags in ((("algo", "net_arch"), [16, 16], []),
                              (("env", "noise"), "paper", ["--init-buffer"]),
                              (("fine_tunes", None), "ego_decay", [])):
        bad = copy.deepcopy(fine)
        if key[1] is None:
            bad[key[0]] = value
        else:
            bad[key[0]][key[1]] = value
        bad_path = tmp_path / "bad.yaml"
        bad_path.write_text(yaml.safe_dump(bad))
        with pytest.raises(SystemExit):
            train.main(["--config", str(bad_path), "--init-from", str(smoke_run), *flags,
                        "--out", str(tmp_path / "bad"), "--no-progress"])
        assert not (tmp_path / "bad").exists()
    bad_out = ["--out", str(tmp_path / "bad"), "--no-progress"]
    for argv in (["--resume", str(out), "--init-from", str(smoke_run)],  # both at once
                 ["--init-buffer"],  # a buffer from no run
                 []):  # a fine-tune config without the run it goes on from
        with pytest.raises(SystemExit):
            train.main(["--config", str(path), *argv, *bad_out])
    assert not (tmp_path / "bad").exists()


def _trained_model(run: Path):
    config = load_config(run / "config.yaml")
    model = load_model(run / "model.zip", config)
    model.load_replay_buffer(run / "checkpoints" / "replay_buffer.pkl")
    return model


def _fixed_transitions(buffer, count: int, seed: int):
    """``count`` (row, env) indices of transitions of ended episodes, drawn with ``seed``."""
    rng = np.random.default_rng(seed)
    rows = rng.integers(0, buffer.pos, 4 * count)
    envs = rng.integers(0, buffer.n_envs, 4 * count)
    ended = buffer.ep_length[rows, envs] > 0
    return rows[ended][:count], envs[ended][:count]


def test_her_relabelling_keeps_error_tolerance_and_reward_consistent(
        smoke_run: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    buffer = _trained_model(smoke_run).replay_buffer
    n_envs = buffer.n_envs
    schedule = GoalTolerance("linear", 0.020, 0.001, 2000)
    batch, envs = _fixed_transitions(buffer, 300, 0)
    monkeypatch.setattr(buffer, "_valid_transitions", lambda size: (batch[:size], envs[:size]))
    obs, actions, next_obs, rewards, dones = buffer.sample_relabelled(len(batch))
    virtual = int(buffer.her_ratio * len(batch))
    assert 0 < virtual < len(batch)
    np.testing.assert_array_equal(actions, buffer.actions[batch, envs])
    # Tolerance in force when each transition was collected: each env advanced its
    # curriculum by n_envs per step (the training callback synchronises it to the same count).
    expected_tolerance = np.array([schedule((index + 1) * n_envs) for index in batch])
    np.testing.assert_allclose(next_obs["observation"][:, TOLERANCE_INDEX], expected_tolerance,
                               rtol=1e-6)
    # Relabelled goals are achieved goals of the same episode, at or after the transition.
    stored_next_achieved = buffer.next_observations["achieved_goal"]
    for row, (index, env_index) in enumerate(zip(batch[:virtual], envs[:virtual])):
        episode_end = buffer.ep_start[index, env_index] + buffer.ep_length[index, env_index]
        future = np.arange(index, episode_end) % buffer.buffer_size
        distances = np.linalg.norm(stored_next_achieved[future, env_index]
                                   - obs["desired_goal"][row], axis=1)
        assert distances.min() == 0.0
    np.testing.assert_array_equal(obs["desired_goal"], next_obs["desired_goal"])
    distance = np.linalg.norm(next_obs["achieved_goal"].astype(np.float64)
                              - next_obs["desired_goal"], axis=1)
    np.testing.assert_array_equal(rewards[:virtual],
                                  -(distance > expected_tolerance)[:virtual].astype(np.float32))
    assert (rewards[:virtual] == 0).any() and (rewards[:virtual] == -1).any()
    # The rest are the stored transitions, as collected; the buffer itself is untouched.
    real = slice(virtual, None)
    np.testing.assert_array_equal(obs["desired_goal"][real],
                                  buffer.observations["desired_goal"][batch[real], envs[real]])
    np.testing.assert_array_equal(rewards[real], buffer.rewards[batch[real], envs[real]])
    np.testing.assert_array_equal(dones, buffer.dones[batch, envs]
                                  * (1 - buffer.timeouts[batch, envs]))
    # The features the networks train on are the runtime's eq. 5 input (policy_input), which
    # the actor's extractor computes from the same dicts when it acts.
    from ctr_core.learning import TrainingBatch, extractor_scaling

    extractor = _trained_model(smoke_run).policy.actor.features_extractor
    scaling = extractor_scaling(extractor)
    monkeypatch.setattr(np.random, "randint", np.random.RandomState(3).randint)
    training = buffer.sample_training_batch(len(batch), scaling)
    assert isinstance(training, TrainingBatch)
    monkeypatch.setattr(np.random, "randint", np.random.RandomState(3).randint)
    obs, actions, next_obs, rewards, dones = buffer.sample_relabelled(len(batch))
    with th.no_grad():
        features = extractor({key: th.as_tensor(value) for key, value in obs.items()}).numpy()
    np.testing.assert_allclose(training.features.numpy(), features, atol=1e-5)
    np.testing.assert_allclose(training.next_features.numpy(),
                               policy_input(next_obs, scaling), atol=1e-5)
    np.testing.assert_array_equal(training.rewards.numpy().ravel(), rewards)


def test_sampling_draws_only_transitions_of_ended_episodes(smoke_run: Path) -> None:
    buffer = _trained_model(smoke_run).replay_buffer
    # Loading ended the last episodes; the last 7 steps of env 0 as an episode still running.
    buffer.ep_length[buffer.pos - 7:buffer.pos, 0] = 0
    np.random.seed(0)
    rows, envs = buffer._valid_transitions(20_000)
    assert (buffer.ep_length[rows, envs] > 0).all() and (rows < buffer.pos).all()
    valid = np.flatnonzero(buffer.ep_length[:buffer.pos].reshape(-1) > 0)
    assert valid.size == buffer.pos * buffer.n_envs - 7
    drawn = np.unique(rows * buffer.n_envs + envs)
    assert set(drawn) <= set(valid) and drawn.size > 0.95 * valid.size  # uniform over them
    buffer.ep_length[:] = 0  # no episode has ended
    with pytest.raises(RuntimeError, match="end of the first episode"):
        buffer._valid_transitions(8)


def test_terminal_on_success_ends_relabelled_transitions_that_reach_their_goal(
        smoke_run: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    buffer = _trained_model(smoke_run).replay_buffer
    assert buffer.terminal_on_success is False  # the paper-settings default
    batch, envs = _fixed_transitions(buffer, 400, 1)
    monkeypatch.setattr(buffer, "_valid_transitions", lambda size: (batch, envs))
    virtual = int(buffer.her_ratio * len(batch))
    stored = buffer.dones[batch, envs] * (1 - buffer.timeouts[batch, envs])

    def sample(terminal_on_success: bool):
        buffer.terminal_on_success = terminal_on_success
        np.random.seed(7)  # the same relabelled goals both times
        _, _, _, rewards, dones = buffer.sample_relabelled(len(batch))
        return rewards, dones

    rewards_off, dones_off = sample(False)
    rewards_on, dones_on = sample(True)
    np.testing.assert_array_equal(rewards_on, rewards_off)
    np.testing.assert_array_equal(dones_off, stored)
    np.testing.assert_array_equal(dones_on[:virtual],
                                  np.maximum(stored, rewards_on == 0)[:virtual])
    np.testing.assert_array_equal(dones_on[virtual:], stored[virtual:])
    assert ((rewards_on == 0) & (stored == 0))[:virtual].any()  # the option changes some


def _reference_update(model, data) -> None:
    """One DDPG + HER update as SB3's modules compute it on observation dicts (features
    extractor, ``q1_forward``, ``polyak_update``): what the fused step must equal."""
    import torch.nn.functional as F
    from stable_baselines3.common.utils import polyak_update

    lowest = -1.0 / (1.0 - model.gamma)
    with th.no_grad():
        next_actions = model.actor_target(data.next_observations)
        next_q = model.critic_target.q1_forward(data.next_observations, next_actions)
        target = data.rewards + (1 - data.dones) * model.gamma * next_q
        if model.clip_target:
            target = target.clamp(lowest, 0.0)
    critic_loss = F.mse_loss(model.critic.q1_forward(data.observations, data.actions), target)
    model.critic.optimizer.zero_grad()
    critic_loss.backward()
    model.critic.optimizer.step()
    actions = model.actor(data.observations)
    actor_loss = (-model.critic.q1_forward(data.observations, actions).mean()
                  + model.action_l2 * actions.pow(2).mean())
    model.actor.optimizer.zero_grad()
    actor_loss.backward()
    model.actor.optimizer.step()
    polyak_update(model.critic.parameters(), model.critic_target.parameters(), model.tau)
    polyak_update(model.actor.parameters(), model.actor_target.parameters(), model.tau)


@pytest.mark.parametrize("by_hand", [True, False], ids=["hand-written", "autograd"])
@pytest.mark.parametrize("regularised", [True, False], ids=["l2-and-clip", "plain-ddpg"])
def test_the_fused_gradient_step_is_the_ddpg_update_of_sb3s_modules(
        smoke_run: Path, monkeypatch: pytest.MonkeyPatch, regularised: bool,
        by_hand: bool) -> None:
    from stable_baselines3.common.logger import configure

    fused, reference = _trained_model(smoke_run), _trained_model(smoke_run)
    for model in (fused, reference):
        model.set_logger(configure(None, []))
        model.action_l2, model.clip_target = (1.0, True) if regularised else (0.0, False)
    # SB3's ReLU MLPs take the hand-written update; other networks are left to autograd.
    assert fused._hand_written_update() is not None
    if not by_hand:
        monkeypatch.setattr(fused, "_hand_written_update", lambda: None)
    batch, envs = _fixed_transitions(fused.replay_buffer, 32, 2)
    for _ in range(3):  # three updates in a row: the optimiser states and targets move too
        for model in (fused, reference):
            monkeypatch.setattr(model.replay_buffer, "_valid_transitions",
                                lambda size: (batch, envs))
        np.random.seed(5)
        data = reference.replay_buffer.sample(len(batch))
        _reference_update(reference, data)
        np.random.seed(5)  # the same relabelled goals
        fused._gradient_steps_now(1, len(batch))
        for name, module in (("actor", "actor"), ("critic", "critic"),
                             ("actor target", "actor_target"),
                             ("critic target", "critic_target")):
            ours = dict(getattr(fused, module).named_parameters())
            theirs = dict(getattr(reference, module).named_parameters())
            assert ours.keys() == theirs.keys()
            for key in ours:
                np.testing.assert_allclose(ours[key].detach().numpy(),
                                           theirs[key].detach().numpy(), atol=2e-6,
                                           err_msg=f"{name} {key}")


def test_the_exploration_action_is_sb3s_on_the_runtimes_features(smoke_run: Path) -> None:
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    model = _trained_model(smoke_run)
    buffer = model.replay_buffer
    rows, envs = _fixed_transitions(buffer, 2, 3)
    model._last_obs = {key: value[rows, envs] for key, value in buffer.observations.items()}
    model.num_timesteps = 10_000
    for noise in (None, NormalActionNoise(np.zeros(6), np.full(6, 0.2))):
        np.random.seed(11)
        ours = model._sample_action(1000, noise, n_envs=2)
        np.random.seed(11)
        theirs = OffPolicyAlgorithm._sample_action(model, 1000, noise, n_envs=2)
        for mine, sb3 in zip(ours, theirs):  # the env's action, then the buffer's
            assert mine.shape == sb3.shape == (2, 6)
            np.testing.assert_allclose(mine, sb3, atol=1e-6)
    # Before learning_starts, SB3's uniform warm-up actions.
    model.num_timesteps = 10
    np.random.seed(11)
    model.action_space.seed(4)
    ours = model._sample_action(1000, None, n_envs=2)
    model.action_space.seed(4)
    theirs = OffPolicyAlgorithm._sample_action(model, 1000, None, n_envs=2)
    np.testing.assert_array_equal(ours[0], theirs[0])


def test_only_sb3s_relu_mlps_are_updated_by_hand() -> None:
    from torch import nn
    from stable_baselines3.common.torch_layers import create_mlp

    from ctr_core.mlp_update import plain_layers

    actor = nn.Sequential(*create_mlp(13, 6, [128, 128], squash_output=True))
    shape = plain_layers(actor)
    assert shape is not None and shape.squashed
    assert [layer.out_features for layer in shape.layers] == [128, 128, 6]
    critic = plain_layers(nn.Sequential(*create_mlp(19, 1, [64])))
    assert critic is not None and not critic.squashed and len(critic.layers) == 2
    for other in (nn.Sequential(*create_mlp(19, 1, [64], activation_fn=nn.Tanh)),
                  nn.Sequential(nn.Linear(4, 4), nn.ReLU()),
                  nn.Linear(4, 1)):
        assert plain_layers(other) is None


CONFIGS = ROOT / "training" / "configs"
CONFIG_FOLDERS = ("paper", "shipped", "ablations")


def test_the_configs_are_arranged_as_paper_shipped_and_ablations() -> None:
    assert sorted(path.name for path in CONFIGS.iterdir()) == sorted(CONFIG_FOLDERS)
    assert {path.stem for path in (CONFIGS / "paper").glob("*.yaml")} == {
        f"{representation}_{curriculum}" for representation in ("ego", "proprio")
        for curriculum in ("constant", "linear", "decay")} | {"ego_decay_robust"}
    # An ablation states what it changes, over a base: a few lines of settings.
    for path in (CONFIGS / "ablations").glob("*.yaml"):
        settings = [line for line in path.read_text().splitlines()
                    if line.strip() and not line.startswith("#")]
        assert settings[0].startswith("base: ") and len(settings) <= 16, path.name


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*/*.yaml")),
                         ids=lambda path: f"{path.parent.name}/{path.stem}")
def test_every_committed_config_loads_and_builds_its_env(path: Path) -> None:
    config = load_config(path)
    assert config.name == path.stem  # the run folder and the README commands use the stem
    # Table II length or longer; a fine-tune goes on from a config beside it.
    assert config.total_steps >= 500_000 or (
        path.parent / f"{config.fine_tunes}.yaml").is_file()
    env = gym.make(ctr_core.ENV_ID, max_episode_steps=config.max_episode_steps,
                   **config.env_kwargs())
    try:
        observation, _ = env.reset(seed=0)
        assert env.observation_space.contains(observation)
    finally:
        env.close()


def test_config_sets_terminal_on_success_and_rejects_non_booleans(tmp_path: Path) -> None:
    from ctr_training.config import ConfigError

    config_path = tmp_path / "terminal.yaml"
    settings = copy.deepcopy(SMOKE_CONFIG)
    settings["algo"]["her_terminal_on_success"] = True
    config_path.write_text(yaml.safe_dump(settings))
    config = load_config(config_path)
    env = training_envs(config.env_kwargs(), 1, 0, 40)
    try:
        model = train.build_model(config, env, tmp_path)
        assert model.replay_buffer.terminal_on_success is True
    finally:
        env.close()
    settings["algo"]["her_terminal_on_success"] = "yes"
    config_path.write_text(yaml.safe_dump(settings))
    with pytest.raises(ConfigError, match="her_terminal_on_success"):
        load_config(config_path)


def test_near_goals_are_a_training_only_section_validated_on_load(tmp_path: Path) -> None:
    """Near goals (ctr_core.goal_sampling): in the training envs only (evaluations keep Table
    II's goals), off by default, and a bad value or a key in the wrong section names itself."""
    from ctr_training.config import ConfigError

    from ctr_core.goal_sampling import NearGoals

    config_path = tmp_path / "goals.yaml"
    settings = copy.deepcopy(SMOKE_CONFIG)
    settings["goal_sampling"] = {"near_goal_fraction": 0.5, "near_goal_radius": 3}
    config_path.write_text(yaml.safe_dump(settings))
    config = load_config(config_path)
    assert config.goal_sampling == {"near_goal_fraction": 0.5, "near_goal_radius": 3.0}
    assert "near_goal_fraction" not in config.eval_env_kwargs()
    assert load_config(CONFIGS / "paper" / "ego_decay.yaml").goal_sampling[
        "near_goal_fraction"] == 0.0
    env = training_envs(config.env_kwargs(), 1, 0, 5, goal_sampling=config.goal_sampling)
    try:
        assert env.env_is_wrapped(NearGoals) == [True]
    finally:
        env.close()
    for section, key, bad in (("goal_sampling", "near_goal_fraction", 1.2),
                              ("goal_sampling", "near_goal_fraction", "half"),
                              ("goal_sampling", "near_goal_radius", 0),
                              ("goal_sampling", "near_goal_radius", True),
                              ("env", "near_goal_fraction", 0.5)):
        broken = copy.deepcopy(settings)
        broken[section][key] = bad
        config_path.write_text(yaml.safe_dump(broken))
        with pytest.raises(ConfigError, match=f"{section}: .*{key}"):
            load_config(config_path)


def test_true_tip_reward_relabels_on_the_true_tip_and_shows_the_measured_error(
        tmp_path: Path) -> None:
    settings = copy.deepcopy(SMOKE_CONFIG)
    settings.update(total_steps=300, checkpoint_every=300)
    settings["env"].update(noise="paper", reward_on_true_tip=True)
    settings["eval"] = {"every_steps": 300, "episodes": 1}
    config_path = tmp_path / "true_tip.yaml"
    config_path.write_text(yaml.safe_dump(settings))
    config = load_config(config_path)
    assert config.env_kwargs()["reward_on_true_tip"] is True
    assert config.eval_env_kwargs()["reward_on_true_tip"] is False  # judged as a robot would
    out = tmp_path / "run"
    assert train.main(["--config", str(config_path), "--out", str(out), "--no-progress"]) == 0
    model = load_model(out / "model.zip", config)
    model.load_replay_buffer(out / "checkpoints" / "replay_buffer.pkl")
    buffer = model.replay_buffer
    buffer.her_ratio = 1.0  # every sampled transition relabelled
    obs, _, next_obs, rewards, _ = buffer.sample_relabelled(300)
    offsets = obs["observation"][:, 10:13]
    assert (np.linalg.norm(offsets, axis=1) > 0).all()  # tracking noise in every transition
    # The reward of a relabelled goal is the true tip's, at the stored tolerance ...
    distance = np.linalg.norm(next_obs["achieved_goal"].astype(np.float64)
                              - next_obs["desired_goal"], axis=1)
    tolerance = next_obs["observation"][:, TOLERANCE_INDEX]
    np.testing.assert_array_equal(rewards, -(distance > tolerance).astype(np.float32))
    # ... and the error the networks see is the measured tip's, for that goal.
    extractor = model.policy.actor.features_extractor
    with th.no_grad():
        features = extractor({key: th.as_tensor(value) for key, value in obs.items()}).numpy()
    np.testing.assert_allclose(features[:, 9:12] * extractor.error_scale,
                               obs["achieved_goal"] + offsets - obs["desired_goal"], atol=1e-7)
    # The exported actor runs on deployment's observations (no offset).
    export(out / "model.zip", tmp_path / "policy")
    runtime = PolicyRuntime.load(tmp_path / "policy")
    env = gym.make(ctr_core.ENV_ID, noise="paper", **runtime.env_kwargs())
    action = runtime.act(env.reset(seed=0)[0])
    assert action.shape == (6,) and np.all(np.abs(action) <= 1.0)
    settings["env"]["reward_on_true_tip"] = "yes"
    config_path.write_text(yaml.safe_dump(settings))
    from ctr_training.config import ConfigError
    with pytest.raises(ConfigError, match="reward_on_true_tip"):
        load_config(config_path)


@pytest.mark.parametrize("reward_on_true_tip", [False, True])
def test_extractor_matches_numpy_policy_input(reward_on_true_tip: bool) -> None:
    env = gym.make(ctr_core.ENV_ID, noise="paper", reward_on_true_tip=reward_on_true_tip)
    scaling = InputScaling(extension=0.2, error=0.005, tolerance=0.02)
    extractor = GoalErrorExtractor(env.observation_space, **GoalErrorExtractor.kwargs_for(scaling))
    observations = [env.reset(seed=seed)[0] for seed in range(8)]
    batch = {key: np.stack([o[key] for o in observations]) for key in observations[0]}
    with th.no_grad():
        torch_features = extractor({k: th.as_tensor(v) for k, v in batch.items()}).numpy()
    np.testing.assert_allclose(torch_features, policy_input(batch, scaling), rtol=1e-5,
                               atol=1e-6)


def test_export_round_trip(smoke_run: Path, tmp_path: Path) -> None:
    config = load_config(smoke_run / "config.yaml")
    export(smoke_run / "model.zip", tmp_path / "policy")
    robot = ctr_core.load_robot()
    runtime = PolicyRuntime.load(tmp_path / "policy", robot_digest=robot.description.digest(),
                                 representation="egocentric")
    model = load_model(smoke_run / "model.zip", config)
    actor64 = copy.deepcopy(model.policy.actor).double()
    env = gym.make(ctr_core.ENV_ID, noise="paper")
    observation, _ = env.reset(seed=5)
    for _ in range(100):
        expected32 = model.predict(observation, deterministic=True)[0]
        with th.no_grad():
            expected64 = actor64({key: th.as_tensor(value[None].astype(np.float64))
                                  for key, value in observation.items()}).numpy()[0]
        action = runtime.act(observation)
        np.testing.assert_allclose(action, expected64, atol=1e-6)
        # The SB3 actor itself runs in float32: it agrees to its own round-off.
        np.testing.assert_allclose(action, expected32, atol=5e-5)
        observation, *_ = env.step(action)
    np.testing.assert_allclose(runtime.joint_delta(observation),
                               runtime.act(observation) * np.array([1e-3] * 3
                                                                   + [np.radians(5)] * 3))
    metadata = json.loads((tmp_path / "policy" / "policy.json").read_text())
    assert metadata["representation"] == "egocentric"
    assert metadata["robot"]["digest"] == robot.description.digest()
    assert metadata["goal_tolerance"] == 0.001


def test_follow_path_cli_tracks_with_the_actor_and_scales_its_actions(
        smoke_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from ctr_core import trajectories
    from ctr_core.evaluation import follow_path
    from ctr_training.follow_path import main as follow_path_main

    export(smoke_run / "model.zip", tmp_path / "policy")
    runtime = PolicyRuntime.load(tmp_path / "policy")
    points = trajectories.make_path("circle", n_points=4)
    common = ["--policy", str(tmp_path / "policy"), "--path", "circle", "--n-points", "4",
              "--steps-per-goal", "3", "--noise", "paper", "--seed", "2"]
    results = {}
    for scale in (1.0, 0.5):
        out = tmp_path / f"scale{scale}.json"
        assert follow_path_main(common + ["--action-scale", str(scale), "--json", str(out),
                                          "--plot", str(tmp_path / "plot.png")]) == 0
        results[scale] = json.loads(out.read_text())
        assert results[scale]["action_scale"] == scale and results[scale]["noise"] == "paper"
        env = gym.make(ctr_core.ENV_ID, noise="paper", **runtime.env_kwargs())
        expected = follow_path(env, lambda o, s=scale: s * runtime.act(o), points, 3, seed=2)
        for key in ("mean_tracking_error_mm", "median_tracking_error_mm"):
            assert results[scale][key] == pytest.approx(expected[key], rel=1e-12)
        assert 0.0 < results[scale]["median_tracking_error_mm"] <= results[scale][
            "max_tracking_error_mm"]
    assert (results[0.5]["mean_tracking_error_mm"]
            != results[1.0]["mean_tracking_error_mm"])  # the scale reached the actions
    assert (tmp_path / "plot.png").stat().st_size > 0
    for bad in ("0", "-0.5", "1.5", "nan"):
        with pytest.raises(SystemExit) as exit_info:
            follow_path_main(common + ["--action-scale", bad])
        assert exit_info.value.code == 2
        assert "--action-scale" in capsys.readouterr().err


def test_exploration_noise_cli_measures_a_larger_tip_move_for_more_noise(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from ctr_training.exploration_noise import main as exploration_noise_main

    config = str(CONFIGS / "ablations" / "ego_decay_annealed.yaml")
    out = tmp_path / "moves.json"
    assert exploration_noise_main(["--config", config, "--scales", "0.4", "0.04",
                                   "--samples", "12", "--json", str(out)]) == 0
    large, small = json.loads(out.read_text())["results"]
    assert (large["scale"], small["scale"]) == (0.4, 0.04)
    for group in ("extension", "rotation", "all"):
        assert large[group]["moves"] > 6 and small[group]["moves"] > 6
        assert large[group]["median_mm"] > 3 * small[group]["median_mm"] > 0.0
    assert "scale 0.4: extension median" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_info:
        exploration_noise_main(["--config", config, "--scales", "1.5"])
    assert exit_info.value.code == 2
    assert exploration_noise_main(["--config", str(tmp_path / "missing.yaml")]) == 2


def test_runtime_rejects_bad_policies(smoke_run: Path, tmp_path: Path) -> None:
    folder = tmp_path / "policy"
    export(smoke_run / "model.zip", folder)
    with pytest.raises(PolicyLoadError, match="no such directory"):
        PolicyRuntime.load(tmp_path / "missing")
    with pytest.raises(PolicyLoadError, match="representation"):
        PolicyRuntime.load(folder, representation="proprioceptive")
    with pytest.raises(PolicyLoadError, match="exported for robot"):
        PolicyRuntime.load(folder, robot_digest="0" * 64)
    weights = folder / "actor.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])
    with pytest.raises(PolicyLoadError, match="corrupt"):
        PolicyRuntime.load(folder)
    (folder / "policy.json").write_text("{not json")
    with pytest.raises(PolicyLoadError, match="not JSON"):
        PolicyRuntime.load(folder)


def test_goal_distance_limit_is_exported_loaded_and_overridden(smoke_run: Path,
                                                               tmp_path: Path) -> None:
    from ctr_training import evaluate

    plain, limited = tmp_path / "plain", tmp_path / "limited"
    export(smoke_run / "model.zip", plain)
    assert export_main([str(smoke_run / "model.zip"), "--out", str(limited),
                        "--goal-distance-limit", "0.05"]) == 0
    assert json.loads((limited / "policy.json").read_text())["goal_distance_limit"] == 0.05
    assert json.loads((plain / "policy.json").read_text())["goal_distance_limit"] is None
    assert PolicyRuntime.load(plain).goal_distance_limit is None
    runtime = PolicyRuntime.load(limited)
    assert runtime.goal_distance_limit == 0.05
    # A far goal: the action is the one for the goal 5 cm along the way; a near one is as is.
    observation, _ = gym.make(ctr_core.ENV_ID).reset(seed=3)
    tip = observation["achieved_goal"].astype(float)
    for goal, shown in ((tip + [0.0, 0.0, 0.2], tip + [0.0, 0.0, 0.05]),
                        (tip + [0.0, 0.02, 0.0], tip + [0.0, 0.02, 0.0])):
        far = {**observation, "desired_goal": goal.astype(np.float32)}
        seen = {**observation, "desired_goal": shown.astype(np.float32)}
        np.testing.assert_allclose(runtime.act(far), PolicyRuntime.load(plain).act(seen),
                                   atol=1e-6)
    # Overrides: 0 is no limit, a number replaces the policy's, a bad one is refused.
    assert PolicyRuntime.load(limited, goal_distance_limit=0.0).goal_distance_limit is None
    assert PolicyRuntime.load(plain, goal_distance_limit=0.02).goal_distance_limit == 0.02
    with pytest.raises(ValueError, match="goal_distance_limit must be >= 0"):
        PolicyRuntime.load(plain, goal_distance_limit=-0.02)
    with pytest.raises(SystemExit):
        export_main([str(smoke_run / "model.zip"), "--out", str(tmp_path / "bad"),
                     "--goal-distance-limit", "-1"])
    assert not (tmp_path / "bad").exists()
    metadata = json.loads((limited / "policy.json").read_text())
    (limited / "policy.json").write_text(json.dumps({**metadata, "goal_distance_limit": "far"}))
    with pytest.raises(PolicyLoadError, match="goal distance limit"):
        PolicyRuntime.load(limited)
    # ctr-evaluate applies and records it, and refuses a negative one.
    out = tmp_path / "figures.json"
    assert evaluate.main(["--policy", str(plain), "--episodes", "2", "--goal-distance-limit",
                          "0.05", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["goal_distance_limit_m"] == 0.05
    with pytest.raises(SystemExit):
        evaluate.main(["--policy", str(plain), "--episodes", "2", "--goal-distance-limit", "-1"])


def test_training_envs_share_total_step_curriculum() -> None:
    env = training_envs({"curriculum": "linear", "curriculum_steps": 1000}, n_envs=3, seed=0,
                        max_episode_steps=10)
    env.reset()
    for _ in range(5):
        env.step(np.zeros((3, 6)))
    steps = env.get_attr("curriculum_step")
    assert steps == [15, 15, 15]
    env.close()


def test_action_noise_shrinks_with_the_tolerance(tmp_path: Path) -> None:
    from ctr_core.learning import CurriculumCallback

    config_path = tmp_path / "noise.yaml"
    config_path.write_text(yaml.safe_dump(dict(SMOKE_CONFIG, algo=dict(
        SMOKE_CONFIG["algo"], action_noise_schedule="tolerance", action_noise_min_scale=0.1))))
    config = load_config(config_path)
    env = training_envs(config.env_kwargs(), 2, 0, 40)
    model = train.build_model(config, env, tmp_path)
    from stable_baselines3.common.logger import configure

    model.set_logger(configure(None, []))
    base = np.asarray(config.algo["action_noise_std"])
    callback = CurriculumCallback(noise_std=base, noise_min_scale=0.1)
    callback.init_callback(model)
    schedule = GoalTolerance("linear", 0.020, 0.001, 2000)
    callback.on_training_start(locals(), globals())
    np.testing.assert_allclose(model.action_noise._sigma, base)
    for step, scale in ((1000, schedule(1000) / 0.020), (5000, 0.1)):
        model.num_timesteps = step
        callback.on_step()  # takes the model's step count, syncs when 1000 steps have passed
        np.testing.assert_allclose(model.action_noise._sigma, base * scale)
    with pytest.raises(ValueError):
        CurriculumCallback(noise_std=base, noise_min_scale=0.0)

    # In learn, SB3 gives each of the 2 envs its own copy of the noise: the schedule must
    # reach the copies, which are what is sampled.
    model.num_timesteps = 1000
    model.learning_starts = 10**6  # collect only
    callback = CurriculumCallback(noise_std=base, noise_min_scale=0.1)
    model.learn(total_timesteps=10, callback=callback, reset_num_timesteps=False)
    copies = model.action_noise.noises
    assert len(copies) == 2
    for copy_ in copies:
        np.testing.assert_allclose(copy_._sigma, base * schedule(1000) / 0.020)
    samples = np.array([model.action_noise()[0] for _ in range(4000)])
    np.testing.assert_allclose(samples.std(axis=0), base * schedule(1000) / 0.020, rtol=0.1)
    env.close()


def test_noise_free_envs_act_with_the_deterministic_actor_in_learn(tmp_path: Path) -> None:
    import torch
    from ctr_training.config import ConfigError
    from stable_baselines3.common.logger import configure

    from ctr_core.learning import CurriculumCallback

    settings = copy.deepcopy(SMOKE_CONFIG)
    settings["algo"].update(action_noise_schedule="tolerance", noise_free_envs=1)
    config_path = tmp_path / "free.yaml"
    config_path.write_text(yaml.safe_dump(settings))
    config = load_config(config_path)
    env = training_envs(config.env_kwargs(), 2, 0, 40)
    try:
        model = train.build_model(config, env, tmp_path)
        model.set_logger(configure(None, []))
        model.learning_starts = 0  # the actor acts from the first step (noise added to it)
        model.gradient_steps = 0  # and stays the same, so its actions can be replayed
        base = np.asarray(config.algo["action_noise_std"])
        callback = CurriculumCallback(noise_std=base, noise_min_scale=0.1, noise_free_envs=1)
        model.learn(total_timesteps=20, callback=callback)
        exploring, free = model.action_noise.noises
        np.testing.assert_allclose(exploring._sigma, base)  # synced at step 0: full scale
        np.testing.assert_array_equal(free._sigma, np.zeros(6))
        samples = np.array([model.action_noise() for _ in range(200)])
        assert np.all(samples[:, 1] == 0.0) and samples[:, 0].std(axis=0).min() > 0.0
        # The stored actions of the noise-free env are the actor's own (in its [-1, 1] units).
        buffer = model.replay_buffer
        stored = buffer.actions[:buffer.pos, 1]
        observations = {key: value[:buffer.pos, 1] for key, value in buffer.observations.items()}
        actor = model.policy.actor
        with torch.no_grad():
            replayed = actor(model.policy.obs_to_tensor(observations)[0]).numpy()
        np.testing.assert_allclose(stored, replayed, atol=1e-5)
    finally:
        env.close()
    with pytest.raises(ValueError, match="noise_std"):
        CurriculumCallback(noise_free_envs=1)
    for bad in (2, -1, True, 0.5):
        broken = copy.deepcopy(settings)
        broken["algo"]["noise_free_envs"] = bad
        config_path.write_text(yaml.safe_dump(broken))
        with pytest.raises(ConfigError, match="noise_free_envs"):
            load_config(config_path)
    settings["algo"]["action_noise_schedule"] = "constant"
    config_path.write_text(yaml.safe_dump(settings))
    with pytest.raises(ConfigError, match="noise_free_envs"):
        load_config(config_path)


def test_overlapped_training_runs_every_gradient_step_while_the_envs_step(
        tmp_path: Path) -> None:
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import configure

    from ctr_core.learning import OverlappedVecEnv

    config_path = tmp_path / "overlap.yaml"
    config_path.write_text(yaml.safe_dump(dict(SMOKE_CONFIG, algo=dict(
        SMOKE_CONFIG["algo"], subprocess_envs=True))))
    config = load_config(config_path)
    counts = {}
    for subprocess in (False, True):
        env = training_envs(config.env_kwargs(), 2, 0, 40, subprocess=subprocess)
        assert isinstance(env, OverlappedVecEnv) == subprocess
        model = train.build_model(config, env, tmp_path)
        model.set_logger(configure(None, []))
        while_waiting = []
        run = model._gradient_steps_now

        def recorded(gradient_steps: int, batch_size: int, run=run, env=env) -> None:
            while_waiting.append((gradient_steps, getattr(env.unwrapped, "waiting", False)))
            run(gradient_steps, batch_size)

        model._gradient_steps_now = recorded

        class UpdatesAtTheEnd(BaseCallback):
            """The updates the model has run when training ends (what the final checkpoint
            saves)."""

            def _on_step(self) -> bool:
                return True

            def _on_training_end(self) -> None:
                self.updates = self.model._n_updates

        at_the_end = UpdatesAtTheEnd()
        model.learn(total_timesteps=300, callback=at_the_end)
        counts[subprocess] = model._n_updates
        assert at_the_end.updates == model._n_updates
        if subprocess:
            # Every update but the one left at the end ran while the workers were stepping.
            assert all(waiting for _, waiting in while_waiting[:-1]) and not while_waiting[-1][1]
            assert env.while_stepping is None  # unhooked after learn
        else:
            assert not any(waiting for _, waiting in while_waiting)
        env.close()
    # learning_starts 100, one update per vec step of 2 envs after that: (300 - 100) / 2.
    assert counts == {False: 100, True: 100}


def test_background_evaluation_writes_the_in_line_rows_in_step_order(tmp_path: Path) -> None:
    from stable_baselines3.common.logger import configure

    from ctr_core.learning import ReachEvalCallback

    config_path = tmp_path / "eval.yaml"
    config_path.write_text(yaml.safe_dump(SMOKE_CONFIG))
    config = load_config(config_path)
    env = training_envs(config.env_kwargs(), 2, 0, 40)
    model = train.build_model(config, env, tmp_path)
    model.set_logger(configure(None, []))
    callbacks = {background: ReachEvalCallback(config.eval_env_kwargs(), 40, 1000, 3,
                                               tmp_path / f"eval-{background}.csv",
                                               background=background)
                 for background in (False, True)}
    for callback in callbacks.values():
        callback.init_callback(model)
        callback.on_training_start(locals(), globals())
    for step in (1000, 2000):
        model.num_timesteps = step
        with th.no_grad():  # a different actor at each evaluation
            for parameter in model.policy.actor.parameters():
                parameter.add_(0.05)
        for callback in callbacks.values():
            callback.on_step()
    assert callbacks[True]._pending  # still running in the worker
    for callback in callbacks.values():
        callback.on_training_end()
    rows = {background: (tmp_path / f"eval-{background}.csv").read_text().splitlines()
            for background in callbacks}
    assert len(rows[False]) == 3 and rows[True] == rows[False]
    assert [row.split(",")[0] for row in rows[True][1:]] == ["1000", "2000"]
    env.close()


def test_evaluate_reports_table_ii_figures_for_policy_and_jacobian(smoke_run: Path,
                                                                   tmp_path: Path) -> None:
    from ctr_training import evaluate

    policy = tmp_path / "policy"
    export(smoke_run / "model.zip", policy)
    for controller, arguments in (("policy", ["--policy", str(policy)]),
                                  ("jacobian", ["--controller", "jacobian"])):
        out = tmp_path / f"{controller}.json"
        assert evaluate.main([*arguments, "--episodes", "3", "--seed", "1",
                              "--json", str(out)]) == 0
        figures = json.loads(out.read_text())
        assert figures["controller"] == controller and figures["episodes"] == 3
        assert figures["goal_tolerance_mm"] == pytest.approx(1.0)
        assert 0.0 <= figures["success_rate"] <= 1.0 and figures["mean_error_mm"] > 0.0
        failures = figures["failures"]
        assert sum(failures["counts"]) == round(3 * (1.0 - figures["success_rate"]))
        assert (sum(failures["mean_error_share_mm"]) + failures["succeeded_mean_error_share_mm"]
                == pytest.approx(figures["mean_error_mm"]))
        # Provenance: the code's commit, the evaluation seed, the actor and its training.
        provenance = figures["provenance"]
        assert provenance["eval_seed"] == 1 and len(provenance["commit"]) == 40
        assert isinstance(provenance["dirty"], bool)
        if controller == "policy":
            from ctr_core.provenance import file_sha256

            assert provenance["actor_sha256"] == file_sha256(policy / "actor.safetensors")
            # The training config's own hash (the name left out), as its run recorded it.
            assert provenance["train_config_sha256"] == load_config(
                smoke_run / "config.yaml").sha256()
            assert provenance["train_seed"] == SMOKE_CONFIG["seed"]
        else:
            assert "actor_sha256" not in provenance
    with pytest.raises(SystemExit):
        evaluate.main(["--episodes", "3"])  # the policy controller needs --policy
    # --action-scale multiplies the actor's actions (recorded), and only the actor's.
    from ctr_core.evaluation import run_episodes

    halved = tmp_path / "halved.json"
    assert evaluate.main(["--policy", str(policy), "--episodes", "3", "--seed", "1",
                          "--action-scale", "0.5", "--json", str(halved)]) == 0
    runtime = PolicyRuntime.load(policy)
    env = gym.make(ctr_core.ENV_ID, resample_start=True, **runtime.env_kwargs())
    expected = run_episodes(env, lambda o: 0.5 * runtime.act(o), 3, 1)
    figures = json.loads(halved.read_text())
    assert figures["action_scale"] == 0.5
    assert figures["mean_error_mm"] == pytest.approx(expected["mean_error_mm"], rel=1e-12)
    assert json.loads((tmp_path / "policy.json").read_text())["action_scale"] == 1.0  # unscaled
    for bad in (["--action-scale", "0"], ["--action-scale", "1.5"], ["--action-scale", "nan"],
                ["--controller", "jacobian", "--action-scale", "0.5"]):
        with pytest.raises(SystemExit):
            evaluate.main(["--policy", str(policy), "--episodes", "3", *bad])


def test_evaluate_judges_success_at_the_goal_tolerance_it_is_given(smoke_run: Path,
                                                                   tmp_path: Path) -> None:
    from ctr_training import evaluate
    from ctr_core.evaluation import run_episodes

    policy = tmp_path / "policy"
    export(smoke_run / "model.zip", policy)  # trained to 1 mm
    out = tmp_path / "wide.json"
    assert evaluate.main(["--policy", str(policy), "--episodes", "3", "--seed", "1",
                          "--goal-tolerance", "0.5", "--json", str(out)]) == 0
    figures = json.loads(out.read_text())
    assert figures["goal_tolerance_mm"] == pytest.approx(500.0)
    # The env judges and shows 0.5 m: the same figures as running it there by hand.
    runtime = PolicyRuntime.load(policy)
    env = gym.make(ctr_core.ENV_ID, resample_start=True,
                   **{**runtime.env_kwargs(), "final_tolerance": 0.5})
    expected = run_episodes(env, runtime.act, 3, 1)
    assert figures["success_rate"] == expected["success_rate"]
    assert figures["mean_error_mm"] == pytest.approx(expected["mean_error_mm"], rel=1e-12)
    for bad in ("0", "-0.001", "nan", "inf"):
        with pytest.raises(SystemExit):
            evaluate.main(["--policy", str(policy), "--episodes", "3", "--goal-tolerance", bad])
    with pytest.raises(ValueError, match="goal_tolerance"):
        evaluate.evaluate(policy, 3, 1, None, goal_tolerance=0.0)


def test_failure_bands_split_failed_episodes_and_their_share_of_the_mean() -> None:
    from ctr_training import evaluate

    errors = np.array([0.5, 0.9, 1.5, 3.0, 4.0, 15.0, 40.0, 1.2])
    successes = np.array([True, True, False, False, False, False, False, True])
    bands = evaluate.failure_bands(errors, successes)
    assert bands["bands_mm"] == ["< 2", "2-5", "5-15", ">= 15"]
    assert bands["counts"] == [1, 2, 0, 2]  # 15 mm itself is far off
    assert bands["mean_error_share_mm"] == pytest.approx([1.5 / 8, 7.0 / 8, 0.0, 55.0 / 8])
    assert bands["succeeded_mean_error_share_mm"] == pytest.approx(2.6 / 8)
    with pytest.raises(ValueError, match="one final error"):
        evaluate.failure_bands(errors, successes[:-1])
    with pytest.raises(ValueError, match="one final error"):
        evaluate.failure_bands(np.array([]), np.array([], dtype=bool))


@pytest.mark.parametrize("representation", ["egocentric", "proprioceptive"])
def test_jacobian_baseline_reaches_a_nearby_goal_through_the_observation(
        representation: str) -> None:
    from ctr_training import evaluate

    robot = ctr_core.load_robot()
    env = gym.make(ctr_core.ENV_ID, max_episode_steps=60, representation=representation,
                   curriculum="constant", substeps=10, robot=robot)
    start = robot.home_joints + np.array([-0.03, -0.02, -0.01, 0.4, -0.3, 0.2])
    start = robot.clip(start)
    goal_joints = robot.clip(start + np.array([-0.01, 0.005, 0.0, 0.3, 0.2, -0.2]))
    goal = robot.forward(goal_joints).position
    act = evaluate.jacobian_policy(env.unwrapped, robot)
    observation, _ = env.reset(seed=0, options={"joints": start, "goal": goal})
    for _ in range(60):
        observation, _, terminated, _, info = env.step(act(observation))
        if terminated:
            break
    assert info["is_success"] and info["error"] <= 1e-3


def _descendants(pid: int) -> list[int]:
    found, todo = [], [pid]
    while todo:
        for task in Path(f"/proc/{todo.pop()}/task").iterdir():
            children = [int(child) for child in (task / "children").read_text().split()]
            found += children
            todo += children
    return found


def _running(pid: int) -> bool:
    try:
        return "zombie" not in Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL])
def test_killed_training_leaves_no_worker_behind(signum: int, tmp_path: Path) -> None:
    import subprocess
    import time

    config_path = tmp_path / "kill.yaml"
    config_path.write_text(yaml.safe_dump(dict(
        SMOKE_CONFIG, total_steps=100_000, eval={"every_steps": 200, "episodes": 20})))
    process = subprocess.Popen(
        [str(Path(sys.executable).parent / "ctr-train"), "--config", str(config_path),
         "--out", str(tmp_path / "run"), "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for line in process.stdout:  # an evaluation has ended and the next one is running
            if line.startswith("eval at 200"):
                break
        workers = _descendants(process.pid)
        # env workers (forkserver and its children), the evaluation worker (spawned)
        assert len(workers) >= 4, workers
    finally:
        process.send_signal(signum)
        code = process.wait(60)
    assert code == (143 if signum == signal.SIGTERM else -signal.SIGKILL)
    deadline = time.monotonic() + 20
    while any(_running(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.1)  # polling /proc: the workers see their parent gone and exit
    assert not [pid for pid in workers if _running(pid)]


def test_diagnose_sorts_every_episode_and_probes_the_critic(smoke_run: Path,
                                                            tmp_path: Path) -> None:
    from ctr_training import diagnose

    policy = tmp_path / "policy"
    export(smoke_run / "model.zip", policy)
    out = tmp_path / "diagnosis.json"
    assert diagnose.main(["--policy", str(policy), "--episodes", "3", "--far-mm", "1000",
                          "--model", str(smoke_run / "model.zip"), "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    summary, episodes = result["summary"], result["episodes"]
    assert len(episodes) == 3 and summary["far"] == 0  # nothing is 1 m off
    successes = sum(episode["success"] for episode in episodes)
    assert summary["stalled"] == 3 - successes
    probed = [episode["critic"] for episode in episodes if "critic" in episode]
    assert len(probed) == summary["stalled"]
    for episode in episodes:  # a path is never shorter than the displacement it makes
        assert episode["end_path_mm"] >= episode["end_displacement_mm"] - 1e-9
        assert 1 <= episode["end_steps"] <= diagnose.MOTION_WINDOW
        cosine = episode["end_action_cosine"]
        assert cosine is None or -1.0 - 1e-9 <= cosine <= 1.0 + 1e-9
        assert set(episode["end_limits"]) <= {name for name, _, _ in Robot.EXTENSION_LIMITS}
    assert 0 <= summary["stalled_moving"] <= summary["stalled"]
    assert summary["stalled_moving"] + summary["stalled_at_rest"] == summary["stalled"]
    assert 0 <= summary["stalled_at_rest_at_a_limit"] <= summary["stalled_at_rest"]
    assert summary["succeeded_at_a_limit"] == sum(
        bool(episode["end_limits"]) for episode in episodes if episode["success"])
    radius = summary["by_goal_radius"]
    assert sum(radius["episodes"]) == 3 and sum(radius["far"]) == summary["far"]
    assert sum(radius["mean_error_share_mm"]) == pytest.approx(
        np.mean([episode["final_error_mm"] for episode in episodes]))
    landings = summary["success_landings"]
    assert landings["successes"] == successes
    for episode in episodes:  # a success's last step began outside the tolerance
        start = episode["entered_from_mm"]
        assert (start is None) or (episode["success"] and start > 1.0)
    noisy = tmp_path / "noisy.json"
    assert diagnose.main(["--policy", str(policy), "--episodes", "2", "--noise", "paper",
                          "--json", str(noisy)]) == 0
    noisy_result = json.loads(noisy.read_text())
    assert noisy_result["summary"]["noise"] == "paper" and summary["noise"] is None
    assert len(noisy_result["episodes"]) == 2
    for probe in probed:
        assert probe["perturbed"] == 300 and 0 <= probe["perturbed_reaching"] <= 300
        assert probe["next_error_actor_mm"] > 0.0 and np.isfinite(probe["q_actor"])


def test_diagnose_restarts_far_episodes_without_disturbing_them(smoke_run: Path,
                                                                tmp_path: Path) -> None:
    from ctr_training import diagnose

    policy = tmp_path / "policy"
    export(smoke_run / "model.zip", policy)
    plain, restarted = tmp_path / "plain.json", tmp_path / "restarted.json"
    common = ["--policy", str(policy), "--episodes", "3", "--far-mm", "0"]  # every one is far
    assert diagnose.main([*common, "--json", str(plain)]) == 0
    assert diagnose.main([*common, "--restart-far", "--json", str(restarted)]) == 0
    before = json.loads(plain.read_text())["episodes"]
    result = json.loads(restarted.read_text())
    # The probes run on copies: the episodes themselves are the same to the last digit.
    without_probes = [{key: value for key, value in row.items() if key != "restart"}
                      for row in result["episodes"]]
    assert without_probes == before
    probes = [row["restart"] for row in result["episodes"]]
    assert len(probes) == 3 and "restart" not in before[0]
    for probe in probes:
        for name in ("jacobian", "policy"):
            assert 1 <= probe[f"{name}_steps"] <= diagnose.RESTART_STEPS
            assert probe[f"{name}_success"] == (probe[f"{name}_error_mm"] <= 1.0)
            # an episode of the probe ends at success, as the env's do
            assert probe[f"{name}_success"] or probe[f"{name}_steps"] == diagnose.RESTART_STEPS
        assert np.all(np.array(probe["policy_mean_abs_action"])
                      >= np.abs(probe["policy_mean_action"]) - 1e-3)
    summary = result["summary"]["restart"]
    assert summary["far_restarted"] == 3
    assert summary["jacobian_reached"] == sum(p["jacobian_success"] for p in probes)
    assert summary["policy_reached"] == sum(p["policy_success"] for p in probes)


def test_diagnose_splits_episodes_by_the_goal_distance_from_the_axis() -> None:
    from ctr_training import diagnose

    rows = [{"goal_mm": [30.0, 40.0, 200.0], "final_error_mm": 0.5, "success": True},  # 50
            {"goal_mm": [0.0, -120.0, 150.0], "final_error_mm": 30.0, "success": False},
            {"goal_mm": [118.0, 0.0, 150.0], "final_error_mm": 0.9, "success": True},
            {"goal_mm": [60.0, 0.0, 300.0], "final_error_mm": 2.0, "success": False}]
    split = diagnose.by_goal_radius(rows, far_mm=15.0, edges_mm=(60.0, 118.0))
    assert split["bands_mm"] == ["0-60", "60-118", ">= 118"]  # an edge opens the next band
    assert split["episodes"] == [1, 1, 2]
    assert split["success_rate"] == [1.0, 0.0, 0.5]
    assert split["far"] == [0, 0, 1]
    assert split["mean_error_share_mm"] == pytest.approx([0.125, 0.5, 7.725])
    empty = diagnose.by_goal_radius(rows[:1], far_mm=15.0, edges_mm=(10.0,))
    assert empty["episodes"] == [0, 1] and empty["success_rate"] == [None, 1.0]
    with pytest.raises(ValueError, match="no episodes"):
        diagnose.by_goal_radius([], far_mm=15.0)


def test_diagnose_reports_where_successes_land_by_where_their_last_step_began() -> None:
    from ctr_training import diagnose

    rows = [{"final_error_mm": 0.8, "success": True, "entered_from_mm": 1.5},
            {"final_error_mm": 0.2, "success": True, "entered_from_mm": 3.0},
            {"final_error_mm": 0.6, "success": True, "entered_from_mm": 1.9},
            {"final_error_mm": 0.4, "success": True, "entered_from_mm": None},  # first step
            {"final_error_mm": 30.0, "success": False, "entered_from_mm": None}]
    landings = diagnose.success_landings(rows, tolerance_mm=1.0, edges_mm=(2.0, 4.0))
    assert landings["successes"] == 4
    assert landings["mean_final_error_mm"] == pytest.approx(0.5)
    assert landings["median_final_error_mm"] == pytest.approx(0.5)
    assert landings["mean_error_share_mm"] == pytest.approx(2.0 / 5)
    assert landings["uniform_mean_mm"] == pytest.approx(0.75)
    assert landings["entered_from_bands_mm"] == ["1-2", "2-4", ">= 4"]
    assert landings["entered"] == [2, 1, 0]  # the first-step success has no step before
    assert landings["mean_final_error_mm_by_band"] == pytest.approx([0.7, 0.2, None])
    failed = diagnose.success_landings(rows[-1:], tolerance_mm=1.0)
    assert failed["successes"] == 0 and failed["mean_final_error_mm"] is None
    assert failed["entered"] == [0, 0, 0, 0]
    with pytest.raises(ValueError, match="no episodes"):
        diagnose.success_landings([], tolerance_mm=1.0)


def test_diagnose_end_motion_tells_an_oscillation_from_rest() -> None:
    from ctr_training import diagnose

    # back and forth by 2 mm for 10 steps: a 20 mm path with no net displacement
    tips = [np.array([0.0, 0.0, 100.0 + 2.0 * (step % 2)]) for step in range(11)]
    joints = [np.array([-0.1, -0.05, 0.0, 3.1, 0.0, 0.0]),
              np.array([-0.1, -0.0503, 0.0, -3.1, 0.0, 0.05])]  # alpha_1 wraps: 0.083 rad
    motion = diagnose.end_motion(tips, joints)
    assert motion["end_path_mm"] == pytest.approx(20.0)
    assert motion["end_displacement_mm"] == pytest.approx(0.0)
    assert motion["end_steps"] == 10
    assert motion["last_step_max_extension_mm"] == pytest.approx(0.3)
    assert motion["last_step_max_rotation_deg"] == pytest.approx(np.degrees(2 * np.pi - 6.2))
    at_rest = diagnose.end_motion([tips[0], tips[0]], [joints[0], joints[0]])
    assert at_rest["end_path_mm"] == 0.0 and at_rest["last_step_max_rotation_deg"] == 0.0


def test_diagnose_action_cosine_tells_a_swing_from_a_push() -> None:
    from ctr_training import diagnose

    action = np.array([0.3, -0.1, 0.0, 0.5, -0.4, 0.1])
    assert diagnose.action_cosine([action * (-1) ** k for k in range(10)]) == pytest.approx(-1.0)
    assert diagnose.action_cosine([action, 2.0 * action, action]) == pytest.approx(1.0)
    turn = [np.eye(6)[0], np.eye(6)[1]]  # at right angles
    assert diagnose.action_cosine(turn) == pytest.approx(0.0)
    assert diagnose.action_cosine([action]) is None  # one step: nothing to compare
    assert diagnose.action_cosine([np.zeros(6), action]) is None


def test_diagnose_one_step_probe_reports_each_offset(
        smoke_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from ctr_training import diagnose

    policy = tmp_path / "policy"
    export(smoke_run / "model.zip", policy)
    out = tmp_path / "one_step.json"
    assert diagnose.main(["--policy", str(policy), "--episodes", "2", "--one-step", "4",
                          "--json", str(out)]) == 0
    summary = json.loads(out.read_text())["summary"]
    probe = summary["one_step"]
    assert probe["states"] == 4 and set(probe["by_offset_mm"]) == {"0", "1", "2", "5"}
    for offset, row in probe["by_offset_mm"].items():
        assert 0.0 <= row["within_tolerance"] <= 1.0
        assert 0.0 <= row["tip_move_median_mm"] <= row["tip_move_p90_mm"]
        assert 0.0 <= row["error_after_median_mm"] <= row["error_after_p90_mm"]
    # Standing still at the goal would be 0 mm: the error after the step is the tip's move.
    assert probe["by_offset_mm"]["0"]["error_after_median_mm"] == pytest.approx(
        probe["by_offset_mm"]["0"]["tip_move_median_mm"], abs=1e-6)
    without = tmp_path / "plain.json"
    assert diagnose.main(["--policy", str(policy), "--episodes", "2", "--json",
                          str(without)]) == 0
    assert "one_step" not in json.loads(without.read_text())["summary"]
    with pytest.raises(SystemExit):
        diagnose.main(["--policy", str(policy), "--one-step", "-1"])
    assert "--one-step" in capsys.readouterr().err


def test_plot_curves_keeps_the_last_row_of_a_re_evaluated_step(tmp_path: Path) -> None:
    from ctr_training import plot_curves

    header = "step,protocol,episodes,mean_error_mm,error_var_mm2,median_error_mm,success_rate,"
    run = tmp_path / "run"
    run.mkdir()
    # cut off after 40k, resumed from the 20k checkpoint: 40k is evaluated twice
    (run / "eval.csv").write_text(header + "mean_episode_steps\n"
                                  "20000,random starts,10,9.0,1.0,8.0,0.1,100\n"
                                  "40000,random starts,10,7.0,1.0,6.0,0.2,90\n"
                                  "40000,random starts,10,5.0,1.0,4.0,0.3,80\n"
                                  "60000,random starts,10,3.0,1.0,2.0,0.4,70\n")
    columns = plot_curves.read_eval(run)
    assert "protocol" not in columns
    assert columns["step"] == [20000.0, 40000.0, 60000.0]
    assert columns["mean_error_mm"] == [9.0, 5.0, 3.0]
    assert columns["success_rate"] == [0.1, 0.3, 0.4]
    out = tmp_path / "curves.png"
    assert plot_curves.main(["--runs", str(run), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (run / "eval.csv").write_text("step,mean_error_mm\n20000,not-a-number\n")
    assert plot_curves.main(["--runs", str(run), "--out", str(tmp_path / "bad.png")]) == 2


def test_set_noise_std_changes_what_sb3s_gaussian_noise_draws() -> None:
    """``set_noise_std`` writes SB3's private ``NormalActionNoise._sigma``: pin that SB3 still
    draws with it, for a single noise and for each env's copy in a ``VectorizedActionNoise``
    (an SB3 upgrade that renamed it would leave the exploration at its first std)."""
    from stable_baselines3.common.noise import NormalActionNoise, VectorizedActionNoise

    from ctr_core.learning import set_noise_std

    std = np.array([0.5, 0.5, 0.5, 0.1, 0.1, 0.1])
    single = NormalActionNoise(mean=np.zeros(6), sigma=np.ones(6))
    set_noise_std(single, std)
    np.random.seed(0)  # NormalActionNoise draws from numpy's global generator
    draws = np.array([single() for _ in range(4000)])
    np.testing.assert_allclose(draws.std(axis=0), std, rtol=0.05)

    vectorised = VectorizedActionNoise(NormalActionNoise(np.zeros(6), np.ones(6)), n_envs=2)
    set_noise_std(vectorised, std, noise_free_envs=1)
    draws = np.array([vectorised() for _ in range(4000)])  # (draws, envs, 6)
    np.testing.assert_allclose(draws[:, 0].std(axis=0), std, rtol=0.05)
    np.testing.assert_array_equal(draws[:, 1], 0.0)  # the noise-free env


def test_a_config_states_what_differs_from_its_base(tmp_path: Path) -> None:
    from ctr_training.config import ConfigError, resolve

    (tmp_path / "parent.yaml").write_text(yaml.safe_dump(SMOKE_CONFIG))
    (tmp_path / "child.yaml").write_text(
        "base: parent\nenv.noise: paper\nalgo:\n  learning_rate: 1.0e-4\nseed: 9\n")
    parent, child = load_config(tmp_path / "parent.yaml"), load_config(tmp_path / "child.yaml")
    assert child.name == "child" and child.seed == 9  # the name is not inherited
    assert child.env == {**parent.env, "noise": "paper"}
    assert child.algo == {**parent.algo, "learning_rate": 1.0e-4}  # a section merges
    assert (child.goal_sampling, child.eval) == (parent.goal_sampling, parent.eval)
    # The hash is of the resolved settings: written out in full, the child hashes the same.
    (tmp_path / "flat.yaml").write_text(yaml.safe_dump({**child.to_dict(), "name": "flat"}))
    assert load_config(tmp_path / "flat.yaml").sha256() == child.sha256() != parent.sha256()
    assert "base" not in resolve(tmp_path / "child.yaml")
    # The shipped robust recipe's chain resolves to the settings it was trained with.
    near = load_config(CONFIGS / "shipped" / "ego_decay_robust_source.yaml")
    assert near.env["noise"] == "paper" and near.env["reward_on_true_tip"] is True
    assert near.goal_sampling["near_goal_fraction"] == 0.5
    for text, message in (("base: missing\n", "cannot read"),
                          ("base: loop\n", "circular base"),
                          ("base: parent\nenvs.noise: paper\n", "dotted key"),
                          ("base: parent\nenv.nosie: paper\n", r"unknown setting.*'nosie'"),
                          ("base: 3\n", "base must be a config name")):
        (tmp_path / "loop.yaml").write_text(text)
        with pytest.raises(ConfigError, match=message):
            load_config(tmp_path / "loop.yaml")


def test_evaluate_records_a_row_with_provenance(smoke_run: Path, tmp_path: Path) -> None:
    from ctr_training import evaluate
    from ctr_training.runs import COLUMNS, read_rows

    policy = tmp_path / "policy"
    export(smoke_run / "model.zip", policy)
    runs = tmp_path / "runs.csv"
    for noise in ("none", "paper"):
        assert evaluate.main(["--policy", str(policy), "--episodes", "2", "--seed", "4",
                              "--noise", noise, "--record", str(runs), "--experiment", "smoke",
                              "--stage", "report"]) == 0
    rows = read_rows(runs)
    assert tuple(rows[0]) == COLUMNS and len(rows) == 2
    row = rows[1]
    assert (row["experiment"], row["trial"], row["stage"], row["noise"], row["eval_seed"],
            row["episodes"], row["protocol"]) == ("smoke", str(policy), "report", "paper", "4",
                                                  "2", "random starts")
    from ctr_core.provenance import file_sha256

    assert row["actor_sha256"] == file_sha256(policy / "actor.safetensors")
    assert row["train_seed"] == str(SMOKE_CONFIG["seed"]) and len(row["commit"]) == 40
    assert float(row["measured_success_rate"]) >= 0.0 and row["steps_per_s"] == ""
    with pytest.raises(SystemExit):  # a row has no column for a diagnostic's scale
        evaluate.main(["--policy", str(policy), "--episodes", "2", "--record", str(runs),
                       "--action-scale", "0.5"])
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    assert evaluate.main(["--policy", str(policy), "--episodes", "1", "--record",
                          str(other)]) == 2
    assert other.read_text() == "a,b\n1,2\n"  # untouched


def test_the_shipped_policies_still_give_their_committed_regression_rows() -> None:
    """Each shipped policy, re-evaluated on the episodes of its committed row (experiment
    ``release``, stage ``regression``), gives that row's figures: the same actor (hash) and
    the same successes; the mean error to 1e-9 mm (the kernels are compiled per machine)."""
    from ctr_training import evaluate
    from ctr_training.runs import read_rows

    from ctr_core.runtime import shipped_policy_names

    rows = [row for row in read_rows() if (row["experiment"], row["stage"]) ==
            ("release", "regression")]
    assert {row["trial"] for row in rows} == set(shipped_policy_names())
    for row in rows:
        runtime = PolicyRuntime.load(row["policy"])
        assert runtime.provenance()["actor_sha256"] == row["actor_sha256"], (
            f"{row['policy']} changed: record its rows again (ctr-evaluate --record)")
        summary = evaluate.evaluate(row["policy"], int(row["episodes"]), int(row["eval_seed"]),
                                    None if row["noise"] == "none" else row["noise"],
                                    resample_start=row["protocol"] == "random starts")
        assert (summary["protocol"], summary["success_rate"], summary["measured_success_rate"]
                ) == (row["protocol"], float(row["success_rate"]),
                      float(row["measured_success_rate"])), row
        assert summary["mean_error_mm"] == pytest.approx(float(row["mean_error_mm"]), abs=1e-9)
