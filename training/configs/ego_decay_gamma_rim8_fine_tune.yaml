# Tuned, fine-tune with more goals on the workspace's rim: ego_decay_gamma_fine_tune.yaml
# (same source config, learning rate and gamma) with env.rim_goal_fraction 0.5: half the
# goals are the one farthest from the robot's axis of 8 sampled goals.
# Why: the shipped policy's far-off failures lie mostly on the rim (goals 118 mm or more
# from the axis, within 5.5 mm of the robot's 123.5 mm lateral reach): over evaluation seeds
# 0-3, 29 of its 44 far-off episodes, from about one goal in seven (diagnose.py's
# by_goal_radius), with the outer tube at a bound and the actor swinging across the goal.
#   train.py --config training/configs/ego_decay_gamma_rim8_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
name: ego_decay_gamma_rim8_fine_tune
fine_tunes: ego_decay_annealed_fine_noise
total_steps: 150000
checkpoint_every: 10000
seed: 1
env:
  representation: egocentric
  curriculum: constant
  initial_tolerance: 0.020
  final_tolerance: 0.001
  curriculum_steps: 200000
  substeps: 10
  rim_goal_fraction: 0.5
  rim_goal_draws: 8
algo:
  n_envs: 2
  learning_rate: 1.0e-4
  learning_starts: 0
  gamma: 0.98
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
