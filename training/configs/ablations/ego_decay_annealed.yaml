# Tuned: egocentric + decay as Table II, with the exploration noise shrinking with the goal
# tolerance (std x tolerance / 20 mm, floored at 0.1 x), so that exploration at the end is
# finer (measured by python -m ctr_training.exploration_noise: the floor moves the tip by a median
# 0.78 mm a step through the extensions, 1.19 mm through the rotations, 1.78 mm all six).
# With the authors' constant noise (0.65 mm per substep, 10 substeps) the evaluation error
# levelled off near 3 mm.
base: ../paper/ego_decay
algo.action_noise_schedule: tolerance
