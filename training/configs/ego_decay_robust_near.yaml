# Robust, reward on the true tip, with near goals: ego_decay_robust_true_reward where half the
# training episodes get a goal within two tolerances of the tip (goal_sampling). Why: on the
# noisy circle the robust actor moves the whole measured error each step and chases the
# 0.8 mm tracking noise (halving its actions at run time takes it from 1.23 to 0.88 mm).
# With the reward on the true tip and the episode ending at success, a start as close to the goal as the noise
# is large rewards the actor for a first step that does not follow the noise; the paper's
# workspace goals almost never start there. Every episode can still end at its first
# success. Evaluations keep Table II's goals.
name: ego_decay_robust_near
total_steps: 500000
seed: 0
env:
  representation: egocentric
  curriculum: decay
  initial_tolerance: 0.020
  final_tolerance: 0.001
  curriculum_steps: 200000
  noise: paper
  reward_on_true_tip: true
goal_sampling:
  near_goal_fraction: 0.5
  near_goal_radius: 2.0
algo:
  n_envs: 2
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.1
