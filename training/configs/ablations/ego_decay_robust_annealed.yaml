# Tuned robust policy: ego_decay_robust (noise-induced env: 1 deg encoders, extension by
# gear ratio 0.001, 0.8 mm tracking) with the exploration noise of ego_decay_annealed, which
# shrinks with the goal tolerance (std x tolerance / 20 mm, floored at 0.1 x).
base: ../paper/ego_decay_robust
algo.action_noise_schedule: tolerance
