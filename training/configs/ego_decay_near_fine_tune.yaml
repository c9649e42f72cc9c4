# Tuned, fine-tune with near goals: ego_decay_fine_tune.yaml (same source run and checkpoint,
# same learning rate) where a third of the training episodes get a goal within 5 tolerances
# (5 mm) of the tip: where the shipped policy's stalls end (1-5 mm off, over half its
# failures).
#   train.py --config training/configs/ego_decay_near_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
# Why: the shipped policy's critic overestimates in the states where it stalls near the
# goal (training/results/README.md, diagnosis), where the buffer holds few transitions.
name: ego_decay_near_fine_tune
fine_tunes: ego_decay_annealed_fine_noise
total_steps: 300000
seed: 1
env:
  representation: egocentric
  curriculum: constant
  initial_tolerance: 0.020
  final_tolerance: 0.001
  curriculum_steps: 200000
goal_sampling:
  near_goal_fraction: 0.3
  near_goal_radius: 5.0
algo:
  n_envs: 2
  learning_rate: 1.0e-4
  learning_starts: 0
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
