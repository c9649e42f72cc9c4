# Tuned, fine-tune against the stalls: ego_decay_gamma_fine_tune.yaml (same source run and
# checkpoint, learning rate and gamma 0.98) with the second of the two training envs acting
# with the deterministic actor, no exploration noise.
# Why: the shipped policy's failures are mostly stalls 1-5 mm off, where the critic thinks the
# actor is a few steps from success. With noise in every training episode the actor's own
# fixed points never reach the buffer (the noise shakes them loose), so the critic never
# learns that staying there is worth the floor; the noise-free evaluation gets stuck in them.
#   train.py --config training/configs/ego_decay_gamma_noise_free_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
name: ego_decay_gamma_noise_free_fine_tune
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
  noise_free_envs: 1
