# Robust, settling at the goal: ego_decay_robust_true_reward (noise-induced env, exploration
# annealed with the tolerance, reward on the true tip) whose episodes end only after three
# successful steps in a row (env success_steps: 3). Why: the noisy circle's error is the
# actor's gain at the goal (training/results/README.md, path following): an actor that moves
# the whole measured error each step keeps the true tip within 1 mm about a third of the time,
# so three in a row by chance are rare, while half the gain keeps it there most of the time.
# Episodes that never end at success (ego_decay_robust_hold.yaml) collapsed; an ending
# success keeps its value of 0 here.
name: ego_decay_robust_settle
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
  success_steps: 3
algo:
  n_envs: 2
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.1
