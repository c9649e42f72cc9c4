# Tuned, fine-tune with a longer horizon: ego_decay_fine_tune.yaml (same source run and
# checkpoint, same learning rate) with gamma 0.98 instead of the authors' 0.95.
# Why: the far-off episodes make half of the fine-tune's Table II mean error, and they never
# get near their goal. At 0.95, reaching in 40 steps is worth -17.4 against -20 for never
# (the median success takes 23 steps), so far from a goal the critic barely tells the way;
# at 0.98 the same is -27.7 against -50.
#   train.py --config training/configs/ego_decay_gamma_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
name: ego_decay_gamma_fine_tune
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
  gamma: 0.98
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
