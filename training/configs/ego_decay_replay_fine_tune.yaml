# Tuned, fine-tune with twice the updates: ego_decay_fine_tune.yaml (same source run and
# checkpoint, same learning rate) with two gradient steps per env step of the two envs
# (a replay ratio of 1 instead of 0.5).
# Why: the critic overestimates where the actor stalls near the goal; more fitting of the
# same data should bring it nearer its targets.
#   train.py --config training/configs/ego_decay_replay_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
name: ego_decay_replay_fine_tune
fine_tunes: ego_decay_annealed_fine_noise
total_steps: 300000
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
  gradient_steps: 2
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
