# Tuned, finer exploration at the end: ego_decay_annealed with the noise annealed all the way
# with the tolerance (std x tolerance / 20 mm, i.e. 0.05 x at the final 1 mm) instead of
# floored at 0.1 x.
# Why: at the 0.1 x floor the rotation noise alone moves the tip by more than the 1 mm to hit.
base: ego_decay_annealed
algo.action_noise_min_scale: 0.05
