# Tuned: egocentric + decay as Table II, with the exploration noise shrinking with the goal
# tolerance (std x tolerance / 20 mm, floored at 0.1 x), so that exploration at the end is
# finer (measured by training/exploration_noise.py: the floor moves the tip by a median
# 0.78 mm a step through the extensions, 1.19 mm through the rotations, 1.78 mm all six).
# With the authors' constant noise (0.65 mm per substep, 10 substeps) the evaluation error
# levelled off near 3 mm (training/results/README.md).
name: ego_decay_annealed
total_steps: 500000
seed: 0
env:
  representation: egocentric
  curriculum: decay
  initial_tolerance: 0.020
  final_tolerance: 0.001
  curriculum_steps: 200000
algo:
  n_envs: 2
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.1
