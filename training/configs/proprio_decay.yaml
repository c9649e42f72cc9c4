# Table II: proprioceptive joints, decay goal-tolerance curriculum (paper settings, DDPG + HER).
name: proprio_decay
total_steps: 500000
seed: 0
env:
  representation: proprioceptive
  curriculum: decay
  initial_tolerance: 0.020     # m, delta(0)
  final_tolerance: 0.001       # m, delta(N_ts)
  curriculum_steps: 200000     # N_ts
  substeps: 10                 # the action is applied 10 times per step, as the authors' env
algo:
  n_envs: 2
