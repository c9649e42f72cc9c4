# Robust, reward on the true tip: ego_decay_robust_annealed (noise-induced env, exploration
# annealed with the tolerance) with the reward, and HER's achieved goal, on the simulator's
# true tip, while the policy still sees the noisy joints and the noisy tip (env
# reward_on_true_tip). Why: with 0.8 mm tracking noise per axis the measured tip of a robot
# at the goal is within 1 mm of it only a third of the time, so the measured-tip reward
# hardly tells "at the goal" from "2 mm short" and the robust annealed run never got precise
# (noise-free circle 2.10 mm; training/results/README.md). Periodic evaluations still judge
# success on the measured tip.
name: ego_decay_robust_true_reward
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
algo:
  n_envs: 2
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.1
