"""CTRReach-v0: goal-env API, curriculum, joint representations, noise."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ctr_core
from ctr_core.evaluation import run_episodes
from ctr_core.goal_sampling import NearGoals, wrap
from ctr_core.curriculum import GoalTolerance
from ctr_core.env import CTRReachEnv, SensorNoise
from ctr_core.joints import joint_features, joints_from_features, to_absolute, to_relative
from ctr_core.observation import (InputScaling, check_goal_distance_limit,
                                  make_observation, policy_input)


@pytest.mark.parametrize("representation", ["egocentric", "proprioceptive"])
@pytest.mark.parametrize("noise", [None, "paper"])
def test_check_env_and_spaces(representation: str, noise: str | None) -> None:
    env = gym.make(ctr_core.ENV_ID, representation=representation, noise=noise)
    check_env(env.unwrapped, skip_render_check=True)
    observation, info = env.reset(seed=3)
    assert env.observation_space.contains(observation)
    assert set(info) >= {"is_success", "error", "goal_tolerance", "snapped"}
    assert env.spec.max_episode_steps == 150


def test_same_seed_same_rollout() -> None:
    def rollout() -> list[np.ndarray]:
        env = gym.make(ctr_core.ENV_ID, noise="paper")
        observation, _ = env.reset(seed=42)
        env.action_space.seed(42)
        trace = [observation["achieved_goal"]]
        for _ in range(30):
            observation, *_ = env.step(env.action_space.sample())
            trace.append(observation["achieved_goal"])
        return trace

    np.testing.assert_array_equal(rollout(), rollout())


def test_first_reset_full_extension_then_start_where_the_robot_is() -> None:
    env = gym.make(ctr_core.ENV_ID, max_episode_steps=5)
    env.reset(seed=0)
    robot = env.unwrapped.robot
    np.testing.assert_array_equal(env.unwrapped.joints, robot.home_joints)
    for _ in range(5):
        env.step(np.ones(6))
    where = env.unwrapped.joints
    env.reset()
    np.testing.assert_array_equal(env.unwrapped.joints, where)
    resampling = gym.make(ctr_core.ENV_ID, resample_start=True)
    resampling.reset(seed=0)
    resampling.reset()
    assert not np.array_equal(resampling.unwrapped.joints, robot.home_joints)


def test_goals_are_reachable_minimum_energy_tips() -> None:
    env = CTRReachEnv()
    for seed in range(5):
        env.reset(seed=seed)
        tip = env.robot.forward(env.goal_joints).position
        np.testing.assert_allclose(env.goal, tip, atol=1e-12)


def test_actions_are_bounded_increments_and_joints_stay_valid() -> None:
    env = CTRReachEnv(max_extension_step=1e-3, max_rotation_step=math.radians(5), substeps=2)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(100):
        before = env.joints
        env.step(rng.uniform(-3, 3, 6))
        after = env.joints
        assert env.robot.is_valid(after)
        assert np.all(np.abs(after[:3] - before[:3]) <= 2e-3 + 1e-12)  # two substeps
        rotation_change = np.angle(np.exp(1j * (after[3:] - before[3:])))
        assert np.all(np.abs(rotation_change) <= math.radians(10) + 1e-9)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0, 0, 0, 0, 0]))


def test_reward_success_and_termination_agree() -> None:
    env = CTRReachEnv(curriculum="constant", final_tolerance=0.5)
    observation, _ = env.reset(seed=0)
    # A huge tolerance: every step succeeds and terminates.
    observation, reward, terminated, truncated, info = env.step(np.zeros(6))
    assert reward == 0.0 and terminated and info["is_success"] and not truncated
    tight = CTRReachEnv(curriculum="constant", final_tolerance=1e-6)
    tight.reset(seed=0)
    _, reward, terminated, _, info = tight.step(np.zeros(6))
    assert reward == -1.0 and not terminated and not info["is_success"]
    assert info["error"] == pytest.approx(np.linalg.norm(tight.tip - tight.goal))


def test_near_goals_lie_within_their_radius_of_the_tip_and_are_off_by_default() -> None:
    def near_goals(**settings) -> gym.Env:
        return NearGoals(gym.make(ctr_core.ENV_ID, curriculum="constant", final_tolerance=0.002,
                                  substeps=1), **settings)

    near = near_goals(near_goal_fraction=1.0, near_goal_radius=1.5)
    near.reset(seed=0)
    reach = near.unwrapped
    distances = []
    for _ in range(30):
        tip = reach.tip
        observation, info = near.reset()  # the next episode starts where the robot is
        distances.append(np.linalg.norm(reach.goal - tip))
        # The reset's observation and info are of the new goal, from the same measurement.
        assert np.array_equal(observation["desired_goal"], reach.goal.astype(np.float32))
        assert info["error"] == pytest.approx(np.linalg.norm(reach.tip - reach.goal))
    assert max(distances) <= 1.5 * 0.002 and min(distances) < 0.5 * 0.002 < max(distances)
    half = near_goals(near_goal_fraction=0.5)
    half.reset(seed=1)
    far = 0
    for _ in range(40):
        tip = half.unwrapped.tip
        half.reset()
        far += np.linalg.norm(half.unwrapped.goal - tip) > 2.0 * 0.002
    assert 8 <= far <= 32  # about half are workspace goals
    # Off (the default), the wrapper draws nothing: the paper's goals, draw for draw.
    plain, off = gym.make(ctr_core.ENV_ID, substeps=1), near_goals()
    plain.reset(seed=3)
    off.reset(seed=3)
    for _ in range(3):
        assert np.array_equal(plain.reset()[0]["desired_goal"], off.reset()[0]["desired_goal"])
    given = np.array([0.05, 0.0, 0.2])
    assert np.array_equal(near.reset(options={"goal": given})[0]["desired_goal"],
                          given.astype(np.float32))  # a goal given is kept
    assert wrap(gym.make(ctr_core.ENV_ID), None).spec.id == ctr_core.ENV_ID  # not wrapped
    for bad in (-0.1, 1.5, "0.5", True, None, float("nan")):
        with pytest.raises(ValueError, match="near_goal_fraction"):
            near_goals(near_goal_fraction=bad)
    for bad in (0, -1.0, float("inf"), "2"):
        with pytest.raises(ValueError, match="near_goal_radius"):
            near_goals(near_goal_radius=bad)


def test_true_tip_reward_keeps_the_measured_error_for_the_policy() -> None:
    kwargs = dict(noise="paper", curriculum="constant", final_tolerance=0.004, substeps=2)
    measured = CTRReachEnv(**kwargs)
    true_tip = CTRReachEnv(reward_on_true_tip=True, **kwargs)
    check_env(CTRReachEnv(reward_on_true_tip=True, **kwargs), skip_render_check=True)
    scaling = InputScaling()
    observations = [measured.reset(seed=5)[0]], [true_tip.reset(seed=5)[0]]
    rng = np.random.default_rng(0)
    for _ in range(12):
        action = rng.uniform(-1.0, 1.0, 6)
        for env, seen in zip((measured, true_tip), observations):
            observation, reward, terminated, _, info = env.step(action)
            seen.append(observation)
            if env is true_tip:
                assert true_tip.observation_space.contains(observation)
                # The reward and the episode end are the true tip's ...
                np.testing.assert_allclose(observation["achieved_goal"], true_tip.tip,
                                           atol=1e-7)
                assert info["is_success"] == (info["error"] <= 0.004) == terminated
                assert reward == (0.0 if info["is_success"] else -1.0)
                # ... while the offset restores the measured one.
                offset = observation["observation"][10:13]
                assert 0.0 < np.linalg.norm(offset) < 0.01
                assert info["measured_error"] == pytest.approx(np.linalg.norm(
                    observation["achieved_goal"] + offset - true_tip.goal), abs=1e-6)
    # Same seed, same noise draws: the policy sees the same state in both envs.
    for plain, with_offset in zip(*observations):
        assert with_offset["observation"].shape == (13,) and plain["observation"].shape == (10,)
        np.testing.assert_allclose(policy_input(with_offset, scaling),
                                   policy_input(plain, scaling), atol=1e-4)
    with pytest.raises(ValueError, match="reward_on_true_tip"):
        CTRReachEnv(noise="paper", reward_on_true_tip="yes")


def test_compute_reward_is_vectorised_with_per_transition_tolerance() -> None:
    env = CTRReachEnv()
    achieved = np.zeros((4, 3))
    desired = np.array([[0.0, 0.0, 0.001], [0.0, 0.0, 0.001], [0.0, 0.002, 0.0],
                        [0.0, 0.002, 0.0]])
    infos = np.array([{"goal_tolerance": t} for t in (0.0015, 0.0005, 0.003, 0.001)])
    np.testing.assert_array_equal(env.compute_reward(achieved, desired, infos),
                                  [0.0, -1.0, 0.0, -1.0])
    assert env.compute_reward(achieved[0], desired[0], {"goal_tolerance": 0.002}) == 0.0


# Curriculum --------------------------------------------------------------------------------


def test_curriculum_values() -> None:
    decay = GoalTolerance("decay", 0.020, 0.001, 200_000)
    linear = GoalTolerance("linear", 0.020, 0.001, 200_000)
    constant = GoalTolerance("constant", 0.020, 0.001, 200_000)
    assert decay(0) == pytest.approx(0.020) and linear(0) == pytest.approx(0.020)
    assert decay(200_000) == pytest.approx(0.001) and linear(200_000) == pytest.approx(0.001)
    assert constant(0) == constant(123_456) == 0.001
    assert decay.decay_rate == pytest.approx(1 - (0.001 / 0.020) ** (1 / 200_000))
    assert decay(50_000) == pytest.approx(0.020 * (1 - decay.decay_rate) ** 50_000)
    assert decay(100_000) == pytest.approx(math.sqrt(0.020 * 0.001))  # geometric midpoint
    assert linear.slope == pytest.approx((0.001 - 0.020) / 200_000)
    assert linear(100_000) == pytest.approx(0.0105)
    for schedule in (decay, linear, constant):
        assert schedule(200_001) == schedule(10**7) == 0.001
    with pytest.raises(ValueError):
        GoalTolerance("cosine")
    with pytest.raises(ValueError):
        decay(-1)


@pytest.mark.parametrize("kind", ["linear", "decay"])
def test_env_curriculum_starts_at_zero_and_counts_total_steps(kind: str) -> None:
    env = CTRReachEnv(curriculum=kind, curriculum_step_scale=4)
    observation, info = env.reset(seed=0)
    assert info["goal_tolerance"] == pytest.approx(0.020)
    assert observation["observation"][-1] == pytest.approx(0.020)
    for _ in range(10):
        _, _, _, _, info = env.step(np.zeros(6))
    schedule = GoalTolerance(kind, 0.020, 0.001, 200_000)
    assert info["goal_tolerance"] == pytest.approx(schedule(40))
    env.set_curriculum_step(300_000)
    assert env.goal_tolerance == pytest.approx(0.001)


# Joint representations ----------------------------------------------------------------------


def test_egocentric_round_trip_and_features() -> None:
    robot = ctr_core.load_robot()
    rng = np.random.default_rng(0)
    joints = np.array([robot.sample_joints(rng) for _ in range(50)])
    relative = to_relative(joints)
    np.testing.assert_allclose(to_absolute(relative), joints, atol=1e-15)
    np.testing.assert_allclose(relative[:, 1], joints[:, 1] - joints[:, 0])
    np.testing.assert_allclose(relative[:, 5], joints[:, 5] - joints[:, 4])
    ego = joint_features(joints, "egocentric")
    proprio = joint_features(joints, "proprioceptive")
    np.testing.assert_allclose(np.arctan2(proprio[:, 1::3], proprio[:, 0::3]),
                               np.angle(np.exp(1j * joints[:, 3:])), atol=1e-12)
    np.testing.assert_allclose(np.arctan2(ego[:, 1::3], ego[:, 0::3]),
                               np.angle(np.exp(1j * relative[:, 3:])), atol=1e-12)
    np.testing.assert_allclose(ego[:, 2::3], relative[:, :3])
    np.testing.assert_allclose(proprio[:, 2::3], joints[:, :3])
    # And back: the same joints, rotations up to whole turns.
    for features, representation in ((ego, "egocentric"), (proprio, "proprioceptive")):
        decoded = joints_from_features(features, representation)
        np.testing.assert_allclose(decoded[:, :3], joints[:, :3], atol=1e-15)
        np.testing.assert_allclose(np.exp(1j * decoded[:, 3:]), np.exp(1j * joints[:, 3:]),
                                   atol=1e-12)


def test_policy_input_is_eq5() -> None:
    q = np.array([-0.1, -0.05, -0.01, 0.3, -1.0, 2.0])
    observation = make_observation(q, [0.01, 0.02, 0.2], [0.0, 0.0, 0.21], 0.005,
                                   "proprioceptive")
    scaling = InputScaling(extension=0.1, error=0.01, tolerance=0.01)
    state = policy_input(observation, scaling)
    assert state.shape == (13,)
    np.testing.assert_allclose(state[:9:3], np.cos(q[3:]), rtol=1e-6)
    np.testing.assert_allclose(state[2:9:3], q[:3] / 0.1, rtol=1e-6)
    np.testing.assert_allclose(state[9:12], np.array([0.01, 0.02, -0.01]) / 0.01, rtol=1e-5)
    assert state[12] == pytest.approx(0.5)


def test_goal_distance_limit_shows_a_far_goal_at_the_limit_in_its_direction() -> None:
    q = np.array([-0.1, -0.05, -0.01, 0.3, -1.0, 2.0])
    scaling = InputScaling()
    tip = np.array([0.01, 0.02, 0.2])
    far = make_observation(q, tip, tip + [0.0, 0.3, -0.4], 0.001, "egocentric")  # 0.5 m
    near = make_observation(q, tip, tip + [0.01, 0.0, 0.0], 0.001, "egocentric")
    limited = policy_input(far, scaling, goal_distance_limit=0.05)
    np.testing.assert_allclose(limited[9:12], np.array([0.0, -0.03, 0.04]) / 0.01, atol=1e-4)
    np.testing.assert_array_equal(limited[:9], policy_input(far, scaling)[:9])
    np.testing.assert_array_equal(policy_input(near, scaling, goal_distance_limit=0.05),
                                  policy_input(near, scaling))
    batch = {key: np.stack([far[key], near[key]]) for key in far}
    np.testing.assert_allclose(policy_input(batch, scaling, goal_distance_limit=0.05),
                               np.stack([limited, policy_input(near, scaling)]))
    at_goal = make_observation(q, tip, tip, 0.001, "egocentric")  # no direction: no change
    np.testing.assert_array_equal(policy_input(at_goal, scaling, goal_distance_limit=0.05),
                                  policy_input(at_goal, scaling))
    # With a true-tip reward the limit is on the error the policy sees: the measured tip's.
    offset = np.array([0.0, 0.0, -0.5])
    with_offset = make_observation(q, tip - offset, tip + [0.0, 0.3, -0.4], 0.001, "egocentric",
                                   measurement_offset=offset)
    np.testing.assert_allclose(policy_input(with_offset, scaling, goal_distance_limit=0.05),
                               limited, atol=1e-4)
    for bad in (0.0, -0.05, float("nan"), float("inf"), True, "0.05"):
        with pytest.raises(ValueError, match="goal distance limit"):
            check_goal_distance_limit(bad)
    assert check_goal_distance_limit(None) is None


# Noise ----------------------------------------------------------------------------------------


def test_noise_statistics_match_the_paper_set() -> None:
    noise = SensorNoise.paper()
    assert noise.rotation == pytest.approx(math.radians(1))
    assert noise.extension == pytest.approx(0.001 * math.radians(1))
    assert noise.tracking == pytest.approx(0.8e-3)
    env = CTRReachEnv(representation="proprioceptive", noise="paper")
    env.reset(seed=0)
    q = env.robot.clip(np.array([-0.2, -0.15, -0.005, 0.5, -0.5, 1.0]))
    env.reset(options={"joints": q})
    rotation, extension, tracking = [], [], []
    for _ in range(3000):
        observation, *_ = env.step(np.zeros(6))
        features = observation["observation"]
        angles = np.arctan2(features[1:9:3], features[0:9:3])
        rotation.append(np.angle(np.exp(1j * (angles - env.joints[3:]))))
        extension.append(features[2:9:3] - env.joints[:3])
        tracking.append(observation["achieved_goal"] - env.tip)
    for samples, std in ((rotation, noise.rotation), (extension, noise.extension),
                         (tracking, noise.tracking)):
        samples = np.array(samples)
        np.testing.assert_allclose(samples.std(axis=0), std, rtol=0.06)
        assert np.abs(samples.mean(axis=0)).max() < 4 * std / math.sqrt(len(samples))
    # The robot itself moves noise-free: the true tip is the model's.
    np.testing.assert_allclose(env.tip, env.robot.forward(env.joints).position, atol=1e-9)


def test_bad_options_are_rejected() -> None:
    with pytest.raises(ValueError):
        CTRReachEnv(representation="allocentric")
    with pytest.raises(ValueError):
        CTRReachEnv(noise="loud")
    with pytest.raises(ValueError):
        CTRReachEnv(noise={"rotation": -1.0})
    with pytest.raises(ValueError):
        CTRReachEnv(max_rotation_step=0.0)
    env = CTRReachEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(6))
    with pytest.raises(ValueError, match="not valid"):
        env.reset(options={"joints": [0.1, 0, 0, 0, 0, 0]})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"speed": 1})


def test_substeps_apply_the_increment_repeatedly() -> None:
    env = CTRReachEnv(substeps=3)
    env.reset(seed=0, options={"joints": [-0.2, -0.15, -0.005, 0.0, 0.0, 0.0]})
    before = env.joints
    env.step(np.array([-0.5, 0.0, 0.0, 0.2, 0.0, 0.0]))
    np.testing.assert_allclose(env.joints - before, [-1.5e-3, 0, 0, 3 * 0.2 * math.radians(5),
                                                     0, 0], atol=1e-12)
    with pytest.raises(ValueError, match="substeps"):
        CTRReachEnv(substeps=0)


def test_a_seed_gives_the_same_goals_and_starts_for_every_policy_and_noise() -> None:
    # Goals and starts come from one stream, sensor noise from another: paired evaluations.
    def episodes(noise, act) -> tuple[list, list]:
        env = gym.make(ctr_core.ENV_ID, max_episode_steps=4, noise=noise, resample_start=True,
                       substeps=1)
        goals, starts = [], []

        def record(episode: int, observation, info: dict, done: bool) -> None:
            if len(goals) == episode:
                goals.append(env.unwrapped.goal.copy())

        original_reset = env.unwrapped.reset

        def reset(**kwargs):
            result = original_reset(**kwargs)
            starts.append(env.unwrapped.joints)
            return result

        env.unwrapped.reset = reset
        summary = run_episodes(env, act, 5, seed=7, on_step=record)
        assert summary["protocol"] == "random starts"
        return goals, starts

    rng = np.random.default_rng(0)
    runs = [episodes(None, lambda observation: np.zeros(6)),
            episodes("paper", lambda observation: np.zeros(6)),
            episodes("paper", lambda observation: rng.uniform(-1, 1, 6))]
    for goals, starts in runs[1:]:
        np.testing.assert_array_equal(goals, runs[0][0])
        np.testing.assert_array_equal(starts[1:], runs[0][1][1:])  # the first: full extension


def test_success_is_judged_on_the_true_tip_and_on_the_measured_one_beside_it() -> None:
    def rates(noise) -> tuple[float, float]:
        env = gym.make(ctr_core.ENV_ID, max_episode_steps=2, noise=noise, curriculum="constant",
                       final_tolerance=0.15, substeps=1)
        summary = run_episodes(env, lambda observation: np.zeros(6), 40, seed=1)
        assert summary["protocol"] == "continuing starts"
        return summary["success_rate"], summary["measured_success_rate"]

    # 10 cm of tracking noise against a 15 cm tolerance: the two judgements differ, and the
    # true one is that of the same episodes without noise (the same goals).
    true_rate, measured_rate = rates({"tracking": 0.1})
    assert true_rate != measured_rate and 0.0 < true_rate < 1.0
    assert rates(None) == (true_rate, true_rate)
