base: ego_decay_robust_true_reward
name: ego_decay_robust_near
goal_sampling.near_goal_fraction: 0.5
