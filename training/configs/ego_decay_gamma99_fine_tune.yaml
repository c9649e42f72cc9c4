# Tuned, fine-tune with a longer horizon still: ego_decay_gamma_fine_tune.yaml with gamma 0.99.
# Why: gamma 0.98 took most of the far-off tail away; at 0.99 reaching a goal in 40 steps is
# worth -33.1 against -100 for never.
#   train.py --config training/configs/ego_decay_gamma99_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
name: ego_decay_gamma99_fine_tune
fine_tunes: ego_decay_annealed_fine_noise
total_steps: 250000
seed: 1
env:
  representation: egocentric
  curriculum: constant
  initial_tolerance: 0.020
  final_tolerance: 0.001
  curriculum_steps: 200000
algo:
  n_envs: 2
  learning_rate: 1.0e-4
  learning_starts: 0
  gamma: 0.99
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
