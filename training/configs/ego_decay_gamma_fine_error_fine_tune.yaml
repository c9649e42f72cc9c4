# Tuned, fine-tune of the finer error input: ego_decay_gamma_fine_tune.yaml (gamma 0.98, a
# fifth of the learning rate, the final 1 mm tolerance throughout) on a run of
# ego_decay_annealed_fine_error.yaml, so the actor and critic keep seeing the tip error at
# 3 mm per unit.
# Why: the shipped policy is this recipe on the 10 mm-per-unit source; the finer input is
# meant for the last millimetre, where the shipped actor's steps land about as deep as a
# uniform landing in the 1 mm ball (training/results/README.md, the landing bullet).
#   train.py --config training/configs/ego_decay_gamma_fine_error_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_error.yaml --init-buffer
name: ego_decay_gamma_fine_error_fine_tune
fine_tunes: ego_decay_annealed_fine_error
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
scaling:
  error: 0.003
