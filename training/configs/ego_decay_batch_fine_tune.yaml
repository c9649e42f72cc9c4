# Tuned, fine-tune with a larger batch: ego_decay_fine_tune.yaml (same source run and
# checkpoint, same learning rate) with batches of 1024 transitions instead of 256.
# Why: the fine-tune's evaluations swing from snapshot to snapshot (1.5-4.2 mm mean on the
# same episodes), and the critic overestimates where the actor stalls; a quarter of the
# gradient noise should steady both.
#   train.py --config training/configs/ego_decay_batch_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
name: ego_decay_batch_fine_tune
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
  batch_size: 1024
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
