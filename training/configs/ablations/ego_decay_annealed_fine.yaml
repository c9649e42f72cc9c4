# Tuned, finer actions: ego_decay_annealed with half the largest step (5 substeps of at most
# 1 mm and 5 deg, not 10) and gamma 0.975, so that the discount spans the same distance
# (1 / (1 - gamma) = 40 steps of half the size, against 20).
# Why: the annealed policy swings across the goal: a step is too coarse for the actor's precision.
base: ego_decay_annealed
env.substeps: 5
algo.gamma: 0.975
