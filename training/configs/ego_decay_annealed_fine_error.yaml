# Tuned, a finer error input: ego_decay_annealed_fine_noise.yaml with the actor and critic
# shown the tip error at 3 mm per unit instead of 10 mm.
# Why: the shipped policy's successes land about as deep as a uniform landing in the 1 mm
# ball, and one of its steps from a goal 2 mm away ends a median 2.08 mm off
# (training/results/README.md, the landing bullet). At 10 mm per unit a 1-2 mm error is an
# input of 0.1-0.2 beside joint inputs of order 1; at 3 mm it is 0.33-0.67.
name: ego_decay_annealed_fine_error
total_steps: 500000
seed: 1
env:
  representation: egocentric
  curriculum: decay
  initial_tolerance: 0.020
  final_tolerance: 0.001
  curriculum_steps: 200000
algo:
  n_envs: 2
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
scaling:
  error: 0.003
