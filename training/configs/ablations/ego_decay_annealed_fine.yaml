# Tuned, finer actions: ego_decay_annealed (exploration noise shrinking with the goal
# tolerance) with half the largest step (5 substeps of at most 1 mm and 5 deg, not 10) and
# gamma 0.975, so that the discount still spans the same distance (1 / (1 - gamma) = 40 steps
# of half the size, against 20). Why (ctr-diagnose on the annealed 500k model, 200
# episodes): 13 of its 14 far-off episodes swing back and forth to the end (median tip path
# 262 mm over the last 10 steps for a net displacement of 2.5 mm; last-step rotations of
# 15 deg), and 10 of its 19 stalls still move (median path 1.5 mm, displacement 0.3 mm).
# The actor overshoots: a step's reach is too coarse for the precision its output has.
base: ego_decay_annealed
env.substeps: 5
algo.gamma: 0.975
