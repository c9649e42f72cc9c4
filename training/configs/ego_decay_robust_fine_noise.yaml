# Robust, reward on the true tip, finer exploration at the end: ego_decay_robust_true_reward
# (the shipped robust policy's config) with the noise annealed all the way with the
# tolerance (0.05 x at the final 1 mm instead of the 0.1 x floor). Why: at the floor the
# rotation noise moves the tip by more than the 1 mm tolerance, so near the goal the
# roll-outs mostly measure the exploration noise, not whether the actor follows the 0.8 mm
# tracking noise (training/results/README.md).
name: ego_decay_robust_fine_noise
total_steps: 500000
seed: 0
env:
  representation: egocentric
  curriculum: decay
  initial_tolerance: 0.020
  final_tolerance: 0.001
  curriculum_steps: 200000
  noise: paper
  reward_on_true_tip: true
algo:
  n_envs: 2
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
