# Robust policy: egocentric + decay, trained in the noise-induced env (1 deg encoders,
# extension by gear ratio 0.001, 0.8 mm tracking).
name: ego_decay_robust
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
