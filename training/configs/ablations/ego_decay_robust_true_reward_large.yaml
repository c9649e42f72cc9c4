# Robust, reward on the true tip, larger: ego_decay_robust_true_reward with the authors'
# successor's network ([256, 256, 256]) and 1,000,000 steps, as ego_decay_annealed_large is
# to ego_decay_annealed.
# Why: the true-tip robust policy tracks less closely than the non-robust one, and against some
# high goals it retracts the tubes and ends far off.
base: ego_decay_annealed_large
env.noise: paper
env.reward_on_true_tip: true
