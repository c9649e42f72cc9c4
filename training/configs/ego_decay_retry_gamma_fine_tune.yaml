# Tuned, the shipped fine-tune recipe on the retry source: ego_decay_gamma_fine_tune.yaml
# (a fifth of the learning rate, the final 1 mm throughout, gamma 0.98) for a run of
# ego_decay_retry.yaml, keeping its retries of failed goals.
#   train.py --config training/configs/ego_decay_retry_gamma_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_retry.yaml --init-buffer
name: ego_decay_retry_gamma_fine_tune
fine_tunes: ego_decay_retry
total_steps: 250000
seed: 1
env:
  representation: egocentric
  curriculum: constant
  initial_tolerance: 0.020
  final_tolerance: 0.001
  curriculum_steps: 200000
  substeps: 10
  retry_failed_fraction: 0.5
algo:
  n_envs: 2
  learning_rate: 1.0e-4
  learning_starts: 0
  gamma: 0.98
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
