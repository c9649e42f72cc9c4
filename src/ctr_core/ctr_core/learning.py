"""stable-baselines3 pieces for training on ``CTRReach-v0`` (imports torch and SB3).

* :class:`HerDDPG` is SB3's DDPG with the two regularisers of the HER paper's DDPG (Andrychowicz
  et al. 2017, used by the authors through OpenAI baselines): an L2 penalty on the actor's
  actions and target values clipped to the range the sparse reward allows;
* :class:`GoalErrorExtractor` forms the state of eq. 5 from the goal-env dict inside the
  network, so relabelled goals change the goal error the networks see;
* :class:`CurriculumHerReplayBuffer` recomputes relabelled rewards with the tolerance stored in
  each transition's next observation (the one in force when it was collected);
* :class:`CurriculumCallback` keeps every env's curriculum on the run's total step count;
* :class:`ReachEvalCallback` evaluates the deterministic actor periodically (Figs. 4-5);
* :class:`OverlappedVecEnv` lets :class:`HerDDPG` run its gradient steps while subprocess envs
  step, so that training uses both cores.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, Callable, NamedTuple

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
import torch.nn.functional as F
from stable_baselines3 import DDPG, HerReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import (ActionNoise, NormalActionNoise,
                                            VectorizedActionNoise)
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.td3.policies import MultiInputPolicy
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecNormalize

from ctr_core.evaluation import BackgroundEvaluation, evaluate_actor
from ctr_core.mlp_update import HandWrittenUpdate, UpdateLosses, plain_layers
from ctr_core.observation import (MEASUREMENT_OFFSET, OBSERVATION_SIZE, POLICY_INPUT_SIZE,
                                  InputScaling, policy_input)
from ctr_core.reward import TOLERANCE_INDEX, sparse_reward


class TrainingBatch(NamedTuple):
    """A replay batch as the networks take it: eq. 5 features (float32 tensors, one row per
    transition) before and after each action, the action, the reward and the done flag."""

    features: th.Tensor
    actions: th.Tensor
    next_features: th.Tensor
    rewards: th.Tensor
    dones: th.Tensor


def extractor_scaling(extractor: "GoalErrorExtractor") -> InputScaling:
    """The input scaling a :class:`GoalErrorExtractor` applies."""
    return InputScaling(extension=1.0 / float(extractor.feature_scale[2]),
                        error=extractor.error_scale, tolerance=extractor.tolerance_scale)


class OverlappedVecEnv(VecEnvWrapper):
    """A vec env that runs ``while_stepping()`` in this process between sending the actions
    and collecting the results, so work here overlaps the envs' own (in subprocesses).

    :param venv: the envs, normally a ``SubprocVecEnv``
    """

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.while_stepping: Callable[[], None] | None = None

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        if self.while_stepping is not None:
            self.while_stepping()
        return self.venv.step_wait()


class HerDDPG(DDPG):
    """DDPG with the HER paper's regularisers.

    Given an :class:`OverlappedVecEnv`, the gradient steps SB3 asks for after each env step are
    run during the next env step instead (the same updates on the same data; the action of
    that step comes from the actor one update earlier). The steps after the last env step
    run before the callbacks see the end of training.

    :param action_l2: weight of the mean squared (normalised) action in the actor loss; keeps
        the actor out of tanh saturation, where DDPG otherwise settles on bang-bang actions
    :param clip_target: clip TD targets to [-1 / (1 - gamma), 0], the value range of the
        sparse -1/0 reward
    :param kwargs: passed to :class:`stable_baselines3.DDPG`
    """

    def __init__(self, *args: Any, action_l2: float = 1.0, clip_target: bool = True,
                 **kwargs: Any) -> None:
        self.action_l2 = float(action_l2)
        self.clip_target = bool(clip_target)
        super().__init__(*args, **kwargs)

    def learn(self, *args: Any, **kwargs: Any) -> "HerDDPG":
        overlapped = self.env if isinstance(self.env, OverlappedVecEnv) else None
        self._pending_gradient_steps = 0
        if overlapped is not None:
            overlapped.while_stepping = self._run_pending_gradient_steps
        try:
            super().learn(*args, **kwargs)
        finally:
            if overlapped is not None:
                overlapped.while_stepping = None
        self._run_pending_gradient_steps()
        return self

    def _run_pending_gradient_steps(self) -> None:
        pending = getattr(self, "_pending_gradient_steps", 0)
        if pending > 0:
            self._pending_gradient_steps = 0
            self._gradient_steps_now(pending, self.batch_size)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        # The last call's steps run now, before the callbacks' end of training (the final
        # checkpoint and evaluation): no env step follows to overlap them with.
        if (isinstance(self.env, OverlappedVecEnv) and self.env.while_stepping is not None
                and self.num_timesteps < self._total_timesteps):
            self._pending_gradient_steps += gradient_steps  # run while the envs next step
        else:
            self._gradient_steps_now(gradient_steps, batch_size)

    def _sample_action(self, learning_starts: int, action_noise: ActionNoise | None = None,
                       n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """SB3's exploration action (the actor's, plus noise, clipped to [-1, 1]; uniform before
        ``learning_starts``), with the actor fed the eq. 5 features of
        :func:`ctr_core.observation.policy_input` (the runtime's own) instead of SB3's
        ``predict``: its tensor conversions, checks and the rescaling there and back cost
        about a tenth of a training step."""
        if (self.num_timesteps < learning_starts or not isinstance(self.action_space, spaces.Box)
                or not isinstance(self.actor.features_extractor, GoalErrorExtractor)):
            return super()._sample_action(learning_starts, action_noise, n_envs)
        features = policy_input(self._last_obs, extractor_scaling(self.actor.features_extractor))
        with th.no_grad():
            scaled_action = self.actor.mu(th.from_numpy(features.astype(np.float32))).numpy()
        if action_noise is not None:
            scaled_action = np.clip(scaled_action + action_noise(), -1, 1)
        return self.policy.unscale_action(scaled_action), scaled_action

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_pending_gradient_steps", "_hand_written"]

    def _gradient_steps_now(self, gradient_steps: int, batch_size: int) -> None:
        """SB3 DDPG's updates (critic, then actor on the updated critic, then the targets) on
        plain MLPs fed the replay buffer's eq. 5 features, so that nothing but the networks'
        own layers runs in torch: by :class:`ctr_core.mlp_update.HandWrittenUpdate` when the
        networks are SB3's ReLU MLPs, else by autograd."""
        if self._vec_normalize_env is not None:
            raise ValueError("HerDDPG trains on unnormalised goal observations: "
                             "VecNormalize is not supported")
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        scaling = extractor_scaling(self.actor.features_extractor)
        update = self._hand_written_update() or self._autograd_update
        actor_parameters = list(self.actor.parameters())
        critic_parameters = list(self.critic.parameters())
        actor_target_parameters = list(self.actor_target.parameters())
        critic_target_parameters = list(self.critic_target.parameters())
        actor_losses, critic_losses = [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            batch = self.replay_buffer.sample_training_batch(batch_size, scaling)
            losses = update(batch, self.gamma, self.action_l2, self.clip_target,
                            self.critic.optimizer, self.actor.optimizer)
            critic_losses.append(losses.critic.detach())
            actor_losses.append(losses.actor.detach())
            with th.no_grad():
                th._foreach_lerp_(critic_target_parameters, critic_parameters, self.tau)
                th._foreach_lerp_(actor_target_parameters, actor_parameters, self.tau)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/actor_loss", float(th.stack(actor_losses).mean()))
        self.logger.record("train/critic_loss", float(th.stack(critic_losses).mean()))

    def _hand_written_update(self) -> HandWrittenUpdate | None:
        """The update with the backward pass written out, if all four networks are plain MLPs
        (:func:`ctr_core.mlp_update.plain_layers`); None otherwise."""
        networks = tuple(plain_layers(network) for network in (
            self.actor.mu, self.critic.q_networks[0], self.actor_target.mu,
            self.critic_target.q_networks[0]))
        if len(self.critic.q_networks) != 1 or None in networks:
            return None
        cached = getattr(self, "_hand_written", None)
        if cached is None or cached.networks != networks:  # its buffers outlive one call
            cached = self._hand_written = HandWrittenUpdate(*networks)
        return cached

    def _autograd_update(self, batch: TrainingBatch, gamma: float, action_l2: float,
                         clip_target: bool, critic_optimizer: th.optim.Optimizer,
                         actor_optimizer: th.optim.Optimizer) -> UpdateLosses:
        """:class:`ctr_core.mlp_update.HandWrittenUpdate`'s update by autograd, for networks of
        any shape. The actor loss's backward stops at the actor's weights (the critic's weight
        gradients it would add are never used)."""
        actor, critic = self.actor.mu, self.critic.q_networks[0]
        actor_target, critic_target = self.actor_target.mu, self.critic_target.q_networks[0]
        with th.no_grad():
            next_actions = actor_target(batch.next_features)
            next_q = critic_target(th.cat([batch.next_features, next_actions], dim=1))
            target = batch.rewards + (1 - batch.dones) * gamma * next_q
            if clip_target:
                target = target.clamp(-1.0 / (1.0 - gamma), 0.0)
        current_q = critic(th.cat([batch.features, batch.actions], dim=1))
        critic_loss = F.mse_loss(current_q, target)
        critic_optimizer.zero_grad()
        critic_loss.backward(inputs=list(self.critic.parameters()))
        critic_optimizer.step()

        actions = actor(batch.features)
        actor_loss = (-critic(th.cat([batch.features, actions], dim=1)).mean()
                      + action_l2 * actions.pow(2).mean())
        actor_optimizer.zero_grad()
        actor_loss.backward(inputs=list(self.actor.parameters()))
        actor_optimizer.step()
        return UpdateLosses(critic_loss, actor_loss)


class GoalPolicy(MultiInputPolicy):
    """SB3's ``MultiInputPolicy`` (DDPG actor and critic on the goal-env dict) that skips the
    train/eval switch when the mode is already set: SB3 switches before every action, and
    walking the module tree twice per env step cost about 5 % of the training time."""

    def set_training_mode(self, mode: bool) -> None:
        if mode != self.training:
            super().set_training_mode(mode)


class GoalErrorExtractor(BaseFeaturesExtractor):
    """Torch twin of :func:`ctr_core.observation.policy_input` (eq. 5, scaled).

    :param observation_space: the env's Dict space
    :param extension_scale: metres per unit of the beta features
    :param error_scale: metres per unit of the goal-error features
    :param tolerance_scale: metres per unit of the tolerance feature
    """

    def __init__(self, observation_space: spaces.Dict, extension_scale: float = 0.1,
                 error_scale: float = 0.01, tolerance_scale: float = 0.01) -> None:
        super().__init__(observation_space, features_dim=POLICY_INPUT_SIZE)
        scale = th.ones(9)
        scale[2::3] = 1.0 / extension_scale
        self.register_buffer("feature_scale", scale)
        self.error_scale = float(error_scale)
        self.tolerance_scale = float(tolerance_scale)

    @classmethod
    def kwargs_for(cls, scaling: InputScaling) -> dict[str, float]:
        return {"extension_scale": scaling.extension, "error_scale": scaling.error,
                "tolerance_scale": scaling.tolerance}

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        base = observations["observation"]
        error = observations["achieved_goal"] - observations["desired_goal"]
        if base.shape[1] > OBSERVATION_SIZE:  # achieved is the true tip: the measured one's error
            error = error + base[:, MEASUREMENT_OFFSET]
        return th.cat([base[:, :9] * self.feature_scale, error / self.error_scale,
                       base[:, TOLERANCE_INDEX:TOLERANCE_INDEX + 1] / self.tolerance_scale],
                      dim=1)


class CurriculumHerReplayBuffer(HerReplayBuffer):
    """``HerReplayBuffer`` whose relabelled rewards use each transition's own tolerance, and
    whose sampling is vectorised numpy.

    SB3 calls ``env.compute_reward`` with empty infos unless ``copy_info_dict`` (a deep copy per
    sample); here the tolerance in force at collection is read from the stored next
    observation instead, and the reward is computed in the buffer (no env round trip). SB3
    lists the valid transitions (a scan of the whole buffer) for every batch; here the few
    draws that land in a running episode are drawn again. :meth:`sample_training_batch`
    gives the batch as the networks' eq. 5 features, which :class:`HerDDPG` trains on.

    :param terminal_on_success: a relabelled transition that reaches its new goal ends there
        (done = 1, target = reward 0), as the env ends an episode at success. Off (the
        default, as SB3 and the authors' stable-baselines), it keeps the stored done and
        bootstraps from the goal state, whose value the critic must learn from the few
        transitions that start at a goal.
    :param args: passed to :class:`stable_baselines3.HerReplayBuffer`
    :param kwargs: passed to :class:`stable_baselines3.HerReplayBuffer`
    """

    # Class default: buffers pickled before the option existed load with it off.
    terminal_on_success = False

    def __init__(self, *args: Any, terminal_on_success: bool = False, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.terminal_on_success = bool(terminal_on_success)

    def to_torch(self, array: np.ndarray, copy: bool = True) -> th.Tensor:
        # Sampled arrays are fresh (fancy indexing): on the CPU, take them without a copy.
        if self.device.type == "cpu" and array.flags.owndata and array.flags.c_contiguous:
            return th.from_numpy(array)
        return super().to_torch(array, copy)

    def sample_training_batch(self, batch_size: int, scaling: InputScaling) -> TrainingBatch:
        """A batch as ``sample`` draws it (uniform over the transitions of ended episodes, a
        ``her_ratio`` share of them relabelled with a goal of their episode), as eq. 5
        features (:func:`ctr_core.observation.policy_input`, the runtime's own) instead of
        observation dicts.

        :param scaling: the networks' input scaling
        """
        observations, actions, next_observations, rewards, dones = \
            self.sample_relabelled(batch_size)

        def tensor(array: np.ndarray) -> th.Tensor:
            return th.from_numpy(np.ascontiguousarray(array, dtype=np.float32))

        return TrainingBatch(
            features=tensor(policy_input(observations, scaling)),
            actions=tensor(actions),
            next_features=tensor(policy_input(next_observations, scaling)),
            rewards=tensor(rewards).reshape(-1, 1),
            dones=tensor(dones).reshape(-1, 1))

    def sample_relabelled(self, batch_size: int) -> tuple[dict[str, np.ndarray], np.ndarray,
                                                          dict[str, np.ndarray], np.ndarray,
                                                          np.ndarray]:
        """``batch_size`` transitions, the first ``her_ratio`` share relabelled: observations,
        actions, next observations, rewards and dones (timeouts are not dones), as numpy."""
        rows, envs = self._valid_transitions(batch_size)
        virtual = int(self.her_ratio * batch_size)
        observations = {key: value[rows, envs] for key, value in self.observations.items()}
        next_observations = {key: value[rows, envs]
                             for key, value in self.next_observations.items()}
        rewards = self.rewards[rows, envs]
        dones = self.dones[rows, envs] * (1 - self.timeouts[rows, envs])
        if virtual:
            goals = self._sample_goals(rows[:virtual], envs[:virtual])
            observations["desired_goal"][:virtual] = goals
            next_observations["desired_goal"][:virtual] = goals
            # r_t depends on s_{t+1}: the next achieved goal and the tolerance of that step.
            rewards[:virtual] = sparse_reward(
                next_observations["achieved_goal"][:virtual], goals,
                next_observations["observation"][:virtual, TOLERANCE_INDEX])
            if self.terminal_on_success:
                dones[:virtual] = np.maximum(dones[:virtual], rewards[:virtual] == 0.0)
        return observations, self.actions[rows, envs], next_observations, rewards, dones

    def _valid_transitions(self, batch_size: int) -> tuple[np.ndarray, np.ndarray]:
        """(row, env) indices of ``batch_size`` transitions drawn uniformly, with replacement,
        among those of ended episodes (as ``sample``), by redrawing the few that fall in a
        running episode instead of listing the valid ones every time."""
        stored = (self.buffer_size if self.full else self.pos) * self.n_envs
        if stored == 0:
            raise RuntimeError("Unable to sample before the end of the first episode")
        flat = np.random.randint(stored, size=batch_size)
        for _ in range(32):
            invalid = np.flatnonzero(self.ep_length.reshape(-1)[flat] == 0)
            if invalid.size == 0:
                return np.divmod(flat, self.n_envs)
            flat[invalid] = np.random.randint(stored, size=invalid.size)
        # Almost nothing valid (no episode ended yet): list the valid transitions.
        valid = np.flatnonzero(self.ep_length.reshape(-1)[:stored] > 0)
        if valid.size == 0:
            raise RuntimeError("Unable to sample before the end of the first episode")
        invalid = self.ep_length.reshape(-1)[flat] == 0
        flat[invalid] = np.random.choice(valid, size=int(invalid.sum()))
        return np.divmod(flat, self.n_envs)

    def sample(self, batch_size: int, env: VecNormalize | None = None
               ) -> DictReplayBufferSamples:
        """SB3's ``sample`` (observation dicts as tensors) on :meth:`sample_relabelled`."""
        observations, actions, next_observations, rewards, dones = \
            self.sample_relabelled(batch_size)
        observations = self._normalize_obs(observations, env)
        next_observations = self._normalize_obs(next_observations, env)
        return DictReplayBufferSamples(
            observations={key: self.to_torch(value) for key, value in observations.items()},
            actions=self.to_torch(actions),
            next_observations={key: self.to_torch(value)
                               for key, value in next_observations.items()},
            dones=self.to_torch(dones).reshape(-1, 1),
            rewards=self.to_torch(self._normalize_reward(rewards.reshape(-1, 1), env)))


def set_noise_std(noise: ActionNoise, std: np.ndarray, noise_free_envs: int = 0) -> None:
    """Set the std of a Gaussian action noise, or of each env's copy inside the
    ``VectorizedActionNoise`` SB3 wraps it in for vectorised envs (the wrapper's own
    ``_sigma`` is never read).

    :param noise_free_envs: the last this many envs' copies get a std of zero, so those envs
        act with the deterministic actor; only once SB3 has made the copies (in ``learn``)
    """
    vectorised = isinstance(noise, VectorizedActionNoise)
    copies = noise.noises if vectorised else [noise]
    if vectorised and not 0 <= noise_free_envs < len(copies):
        raise ValueError(f"noise_free_envs must leave at least one of the {len(copies)} envs "
                         f"exploring, got {noise_free_envs}")
    first_free = len(copies) - (noise_free_envs if vectorised else 0)
    for index, each in enumerate(copies):
        if not isinstance(each, NormalActionNoise):
            raise TypeError(f"cannot rescale {type(each).__name__}: not a NormalActionNoise")
        each._sigma = np.zeros(len(std)) if index >= first_free else np.array(std, dtype=float)


class CurriculumCallback(BaseCallback):
    """Sets every training env's curriculum step to the model's total step count, at the start
    (and so after a resume) and every ``sync_every`` steps.

    Between syncs each env advances by its ``curriculum_step_scale`` (the number of envs).

    :param sync_every: steps between syncs
    :param noise_std: if given, the base std of the model's Gaussian action noise, scaled at
        each sync by the tolerance in force over the initial tolerance (exploration shrinks
        with the goal it has to hit), never below ``noise_min_scale``
    :param noise_min_scale: floor of that scale
    :param noise_free_envs: the last this many training envs act without noise, so the
        buffer also holds the deterministic actor's own episodes, the stalls included that
        noise would shake loose (needs ``noise_std``)
    """

    def __init__(self, sync_every: int = 1000, noise_std: np.ndarray | None = None,
                 noise_min_scale: float = 1.0, noise_free_envs: int = 0,
                 verbose: int = 0) -> None:
        super().__init__(verbose)
        self.sync_every = int(sync_every)
        self.noise_std = None if noise_std is None else np.asarray(noise_std, dtype=float)
        if not 0.0 < noise_min_scale <= 1.0:
            raise ValueError(f"noise_min_scale must be in (0, 1], got {noise_min_scale}")
        self.noise_min_scale = float(noise_min_scale)
        if noise_free_envs and self.noise_std is None:
            raise ValueError("noise_free_envs needs noise_std (the tolerance noise schedule)")
        self.noise_free_envs = int(noise_free_envs)
        self._last_sync = -1

    def _sync(self) -> None:
        self.training_env.env_method("set_curriculum_step", int(self.num_timesteps))
        self._last_sync = self.num_timesteps
        tolerance = self.training_env.get_attr("goal_tolerance", indices=[0])[0]
        self.logger.record("curriculum/goal_tolerance_mm", tolerance * 1e3)
        if self.noise_std is not None:
            schedule = self.training_env.get_attr("tolerance_schedule", indices=[0])[0]
            scale = max(self.noise_min_scale, tolerance / schedule.initial)
            set_noise_std(self.model.action_noise, self.noise_std * scale, self.noise_free_envs)
            self.logger.record("curriculum/action_noise_scale", scale)

    def _on_training_start(self) -> None:
        self._sync()

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last_sync >= self.sync_every:
            self._sync()
        return True


def actor_layers(model: DDPG) -> tuple[list[tuple[np.ndarray, np.ndarray]], InputScaling]:
    """The actor's linear layers [(W, b), ...] (input first) and its input scaling, as numpy
    copies: what ``ctr-export`` writes and :func:`ctr_core.runtime.mlp_actions` runs.

    :raises ValueError: the actor is not a ReLU MLP with a tanh output
    """
    actor = model.policy.actor
    linears = [layer for layer in actor.mu if isinstance(layer, th.nn.Linear)]
    others = {type(layer).__name__ for layer in actor.mu if not isinstance(layer, th.nn.Linear)}
    if others != {"ReLU", "Tanh"}:
        raise ValueError(f"unsupported actor layers {sorted(others)} (expected ReLU and Tanh)")
    scaling = extractor_scaling(actor.features_extractor)
    return ([(layer.weight.detach().cpu().numpy().copy(), layer.bias.detach().cpu().numpy().copy())
             for layer in linears], scaling)


# on_evaluated(step, summary, layers, scaling): an evaluated actor, as its row is written.
EvaluatedActor = Callable[[int, dict[str, float], list, InputScaling], None]


class ReachEvalCallback(BaseCallback):
    """Periodic evaluation of the deterministic actor: mean final error and success rate vs
    training step (success at the final tolerance, and at the curriculum's tolerance in
    force then, ``success_rate_at_tolerance``), logged to TensorBoard/CSV and appended to
    ``csv_path``.

    The actor is evaluated as exported (numpy, :func:`ctr_core.runtime.mlp_actions`), on a
    copy of its weights taken at the evaluation step. With ``background``, the episodes run in
    a worker process while training goes on (one at a time: training waits for the previous
    one when the next is due); rows are written in step order as they finish, and all of them
    before training ends.

    :param env_kwargs: ``CTRReach-v0`` options of the evaluation (final tolerance, no curriculum)
    :param max_episode_steps: episode time limit
    :param every_steps: evaluate every this many total steps
    :param episodes: episodes per evaluation
    :param csv_path: where to append ``step, mean_error_mm, success_rate, ...``
    :param seed: seed of each evaluation's first reset (same goals every time)
    :param background: evaluate in a worker process (the second core) instead of in line
    :param on_evaluated: called as each row is written, with the step, the summary and the
        actor that was evaluated (its layers and input scaling), e.g. to keep the best one
    """

    def __init__(self, env_kwargs: dict[str, Any], max_episode_steps: int, every_steps: int,
                 episodes: int, csv_path: Path, seed: int = 12345, background: bool = False,
                 on_evaluated: EvaluatedActor | None = None, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.env_kwargs = dict(env_kwargs)
        self.max_episode_steps = int(max_episode_steps)
        self.every_steps = int(every_steps)
        self.episodes = int(episodes)
        self.csv_path = Path(csv_path)
        self.seed = seed
        self.background = bool(background)
        self.on_evaluated = on_evaluated
        self._next = 0
        # (step, evaluation, (layers, scaling)), oldest first
        self._pending: list[tuple[int, BackgroundEvaluation, tuple]] = []

    def _on_training_start(self) -> None:
        self._next = (self.num_timesteps // self.every_steps + 1) * self.every_steps

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.every_steps
            self.evaluate()
        while self._pending and self._pending[0][1].done():
            step, evaluation, actor = self._pending.pop(0)
            self._record(step, evaluation.result(), actor)
        return True

    def _on_training_end(self) -> None:
        self._wait_for_pending()

    def _wait_for_pending(self) -> None:
        while self._pending:
            step, evaluation, actor = self._pending.pop(0)
            self._record(step, evaluation.result(), actor)

    def close(self) -> None:
        """Stop any evaluation still running (training was cut short); its row is lost."""
        for _, evaluation, _ in self._pending:
            evaluation.cancel()
        self._pending.clear()

    def evaluate(self) -> dict[str, float] | None:
        """Evaluate the actor as it is now; returns the summary, or None if it runs in the
        background."""
        layers, scaling = actor_layers(self.model)
        # The curves show success at the final tolerance and at the one training is at.
        in_force = float(self.training_env.get_attr("goal_tolerance", indices=[0])[0])
        arguments = (layers, scaling, self.env_kwargs, self.max_episode_steps, self.episodes,
                     self.seed, in_force)
        if self.background:
            # One worker at a time: one still running when the next is due is waited for.
            self._wait_for_pending()
            self._pending.append((self.num_timesteps, BackgroundEvaluation(*arguments),
                                  (layers, scaling)))
            return None
        summary = evaluate_actor(*arguments)
        self._record(self.num_timesteps, summary, (layers, scaling))
        return summary

    def _record(self, step: int, summary: dict[str, float], actor: tuple) -> None:
        for key in ("mean_error_mm", "success_rate", "median_error_mm",
                    "success_rate_at_tolerance"):
            self.logger.record(f"eval/{key}", summary[key])
        new_file = not self.csv_path.exists()
        with self.csv_path.open("a", newline="") as handle:
            writer = csv.writer(handle)
            if new_file:
                writer.writerow(["step", *summary])
            writer.writerow([step, *summary.values()])
        if self.verbose:
            print(f"eval at {step}: {summary['mean_error_mm']:.2f} mm, "
                  f"success {summary['success_rate']:.2f}")
        if self.on_evaluated is not None:
            self.on_evaluated(step, summary, *actor)


def training_envs(env_kwargs: dict[str, Any], n_envs: int, seed: int,
                  max_episode_steps: int, subprocess: bool = False,
                  goal_sampling: dict[str, Any] | None = None) -> VecEnv:
    """Vectorised, monitored ``CTRReach-v0`` envs whose curricula advance by ``n_envs`` per
    step (the total step count), seeded ``seed + rank`` at their first reset.

    :param subprocess: one process per env, wrapped in :class:`OverlappedVecEnv` (training
        overlaps the env steps); otherwise all in this process (``DummyVecEnv``)
    :param goal_sampling: training-only goal sampling (:func:`ctr_core.goal_sampling.wrap`)
    """
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    kwargs = dict(env_kwargs, curriculum_step_scale=n_envs)

    def factory() -> gym.Env:
        import ctr_core  # noqa: F401  (registers the env id in subprocesses too)

        from ctr_core.goal_sampling import wrap

        env = gym.make("CTRReach-v0", max_episode_steps=max_episode_steps, **kwargs)
        return Monitor(wrap(env, goal_sampling), info_keywords=("is_success",))

    if not subprocess:
        vec_env = DummyVecEnv([factory] * n_envs)
        vec_env.seed(seed)
        return vec_env
    # forkserver: the workers start clean (no torch threads or state inherited by fork).
    workers = SubprocVecEnv([factory] * n_envs, start_method="forkserver")
    workers.seed(seed)
    return OverlappedVecEnv(workers)
