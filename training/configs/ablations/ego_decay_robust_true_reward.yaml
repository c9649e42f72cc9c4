# Robust, rewarded on the true tip: ego_decay_robust_annealed with the sparse reward judged on
# the true tip instead of the measured one (the policy still sees the measured one).
base: ego_decay_robust_annealed
env.reward_on_true_tip: true
