# Tuned, fine-tune with gamma 0.98 at a slower pace: ego_decay_gamma_fine_tune.yaml (same
# source run and checkpoint, gamma 0.98) at 3e-5, under a third of its learning rate.
# Why: on a second run of the source config (same seed, not the same run: training is not
# bit-reproducible), the gamma fine-tune peaked at its 50k snapshot and then drifted off,
# its far-off episodes growing at every snapshot; a smaller step should keep what the first
# updates gain.
#   train.py --config training/configs/ego_decay_gamma_slow_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
name: ego_decay_gamma_slow_fine_tune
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
  learning_rate: 3.0e-5
  learning_starts: 0
  gamma: 0.98
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
