# Robust, reward on the true tip, larger: ego_decay_robust_true_reward with the authors'
# successor's network ([256, 256, 256]) and 1,000,000 steps, as ego_decay_annealed_large is
# to ego_decay_annealed. Why: the true-tip robust policy tracks the noisy circle at 1.237 mm
# over five noise seeds, 0.04 mm short of the 1.2 mm target and of the non-robust policy, and
# in 22 of 200 noisy Table II episodes it retracts the tubes against a high goal and ends
# more than 100 mm off.
base: ego_decay_annealed_large
env.noise: paper
env.reward_on_true_tip: true
