# Robust, holding the goal: ego_decay_robust_true_reward (noise-induced env, exploration
# annealed with the tolerance, reward on the true tip) with episodes that do not end at
# success (env terminate_on_success: false), so the policy also learns to stay at the goal.
# Why: path following holds each goal for 20 steps, and there a memoryless policy that
# moves the whole measured error each step chases the 0.8 mm tracking noise. Scaling the
# shipped policies' actions by 0.5 at run time takes them from 1.26 (robust) and 1.20 mm
# (non-robust) to 0.91 and 0.77 mm on the noisy circle (noise seeds 5-9): the gain near the
# goal, not the reach, sets the error there. Episodes that end at success never reward a
# lower gain; with the true-tip reward, staying within 1 mm of the goal does.
name: ego_decay_robust_hold
total_steps: 500000
seed: 0
env:
  representation: egocentric
  curriculum: decay
  initial_tolerance: 0.020
  final_tolerance: 0.001
  curriculum_steps: 200000
  noise: paper
  substeps: 10
  reward_on_true_tip: true
  terminate_on_success: false
algo:
  n_envs: 2
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.1
