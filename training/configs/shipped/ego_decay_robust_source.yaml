# The shipped ego_decay_robust policy, stage 1 of 2 (from scratch): the paper's robust policy
# (ego_decay with the paper's sensor noise) rewarded on the true tip instead of the measured
# one, half of its training goals sampled near the tip, and the exploration noise shrinking
# with the goal tolerance. Stage 2, shipped/ego_decay_robust.yaml, fine-tunes a run of it.
base: ../paper/ego_decay_robust
seed: 1
env.reward_on_true_tip: true
goal_sampling.near_goal_fraction: 0.5
algo.action_noise_schedule: tolerance
