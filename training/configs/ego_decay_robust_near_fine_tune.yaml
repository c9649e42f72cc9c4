# Robust, fine-tune: ego_decay_fine_tune.yaml's recipe for a robust run. 300,000 more steps of
# a run of ego_decay_robust_near.yaml (true-tip reward, half the episodes with near goals) at
# a fifth of its learning rate, from its 500k checkpoint with its replay buffer:
#   train.py --config training/configs/ego_decay_robust_near_fine_tune.yaml \
#       --init-from RUN_OF_THAT_CONFIG --init-buffer
# Why: the same fine-tune of the non-robust run raised its success rate (training/results/
# README.md), while one from the non-robust run's networks into the noisy env, with a fresh
# buffer, fell apart (ego_decay_robust_fine_tune.yaml). Steps count from 0 here, so the
# curriculum is constant (the final 1 mm throughout) and the exploration noise is the
# source's at 1 mm (its 0.1 x floor).
name: ego_decay_robust_near_fine_tune
fine_tunes: ego_decay_robust_near
total_steps: 300000
seed: 1
env:
  representation: egocentric
  curriculum: constant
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
  learning_rate: 1.0e-4
  learning_starts: 0
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.1
