# Tuned, failed goals retried from the start: ego_decay_annealed_fine_noise.yaml (the source
# of the shipped ego_decay) with env.retry_failed_fraction 0.5: after a failed training
# episode, half the resets keep its goal, so the next episode starts where the failure ended.
# Why: the deterministic actor's far-off failures swing across a goal, or push against a joint
# limit (the outer tube's 15 mm of travel), in states that exploration noise rarely leaves
# the robot in; retried from the first step, they shape the buffer from the start (as a
# fine-tune, ego_decay_gamma_retry5_fine_tune.yaml, they changed little).
name: ego_decay_retry
total_steps: 500000
seed: 0
env:
  representation: egocentric
  curriculum: decay
  initial_tolerance: 0.020
  final_tolerance: 0.001
  curriculum_steps: 200000
  substeps: 10
  retry_failed_fraction: 0.5
algo:
  n_envs: 2
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
