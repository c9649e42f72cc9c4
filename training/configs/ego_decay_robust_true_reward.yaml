base: ego_decay_robust
name: ego_decay_robust_true_reward
env.reward_on_true_tip: true
algo.action_noise_schedule: tolerance
algo.action_noise_min_scale: 0.1
