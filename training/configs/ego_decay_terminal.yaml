# Tuned: ego_decay_annealed (exploration noise shrinking with the goal tolerance) plus
# relabelled transitions that end at success (algo.her_terminal_on_success), as the env's
# episodes do. Why: at the paper settings most unsuccessful episodes stall 1-4 mm short
# of the goal, where the critic's median value is -2.8 and the true one near the floor,
# -20 (training/diagnose.py);
# with done = 1 a relabelled success is worth exactly 0, not a bootstrap from goal states
# the critic rarely sees.
name: ego_decay_terminal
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
  her_terminal_on_success: true
