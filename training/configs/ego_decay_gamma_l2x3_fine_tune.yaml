# Tuned, fine-tune with a stronger action penalty: ego_decay_gamma_fine_tune.yaml (same source
# config, learning rate and gamma) with action_l2 3.0 instead of the HER paper's 1.0.
# Why: at 0.1 (ego_decay_gamma_l2_fine_tune.yaml) the failures that end under 2 mm off
# doubled; the stalls are two-step swings across the goal, and smaller actions should
# swing less.
#   train.py --config training/configs/ego_decay_gamma_l2x3_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
name: ego_decay_gamma_l2x3_fine_tune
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
algo:
  n_envs: 2
  learning_rate: 1.0e-4
  learning_starts: 0
  gamma: 0.98
  action_l2: 3.0
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
