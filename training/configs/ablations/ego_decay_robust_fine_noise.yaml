# Robust, reward on the true tip, finer exploration at the end: ego_decay_robust_true_reward
# (the shipped robust policy's config) with the noise annealed all the way with the
# tolerance (0.05 x at the final 1 mm instead of the 0.1 x floor). Why: at the floor the
# rotation noise moves the tip by more than the 1 mm tolerance, so near the goal the
# roll-outs mostly measure the exploration noise, not whether the actor follows the 0.8 mm
# tracking noise.
base: ego_decay_robust_true_reward
algo.action_noise_min_scale: 0.05
