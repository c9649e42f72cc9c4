# Table II: egocentric joints, decay goal-tolerance curriculum (paper settings, DDPG + HER).
total_steps: 500000
seed: 0
env:
  representation: egocentric
  curriculum: decay
  initial_tolerance: 0.020     # m, delta(0)
  final_tolerance: 0.001       # m, delta(N_ts)
  curriculum_steps: 200000     # N_ts
algo:
  n_envs: 2
