# Tuned robust policy: ego_decay_robust (noise-induced env: 1 deg encoders, extension by
# gear ratio 0.001, 0.8 mm tracking) with the exploration noise of ego_decay_annealed, which
# shrinks with the goal tolerance (std x tolerance / 20 mm, floored at 0.1 x).
name: ego_decay_robust_annealed
total_steps: 500000
seed: 0
env:
  representation: egocentric
  curriculum: decay
  initial_tolerance: 0.020
  final_tolerance: 0.001
  curriculum_steps: 200000
  noise: paper
algo:
  n_envs: 2
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.1
