# Robust, reward on the true tip, finer exploration at the end: ego_decay_robust_true_reward
# with the noise annealed all the way with the tolerance (0.05 x at the final 1 mm instead of
# the 0.1 x floor).
# Why: at the floor the exploration noise, not the 0.8 mm tracking noise, dominates near the goal.
base: ego_decay_robust_true_reward
algo.action_noise_min_scale: 0.05
