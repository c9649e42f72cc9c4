# Tuned, fine-tune that retries failed goals: ego_decay_gamma_fine_tune.yaml (same source
# config, learning rate and gamma) with env.retry_failed_fraction 0.9: after a failed
# training episode, 90% of resets keep its goal, so the next episode starts from where the
# failure ended.
# Why: the deterministic actor's failures, far off or 1-5 mm off, are two-step swings across
# the goal (it alternates between two actions of opposite sign); with exploration noise in
# training such states are rare, and a retry gives the critic and actor episodes there.
#   train.py --config training/configs/ego_decay_gamma_retry9_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
name: ego_decay_gamma_retry9_fine_tune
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
  retry_failed_fraction: 0.9
algo:
  n_envs: 2
  learning_rate: 1.0e-4
  learning_starts: 0
  gamma: 0.98
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
