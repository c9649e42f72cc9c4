# Tuned, from scratch with the longer horizon: ego_decay_annealed_fine_noise.yaml with gamma
# 0.98 instead of the authors' 0.95, from the first step.
# Why: gamma 0.98 is what cut the far-off tail in the fine-tune (ego_decay_gamma_fine_tune.yaml);
# this asks whether the whole run learns the far reaches better with it, without a source run.
#   train.py --config training/configs/ego_decay_gamma.yaml --seed 1
name: ego_decay_gamma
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
  gamma: 0.98
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
