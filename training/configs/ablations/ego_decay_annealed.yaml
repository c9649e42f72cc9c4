# Tuned: egocentric + decay as Table II, with the exploration noise shrinking with the goal
# tolerance (std x tolerance / 20 mm, floored at 0.1 x), so that exploration at the end is finer.
# Why: the authors' constant noise moves the tip by more than the final 1 mm tolerance at every
# step, so the buffer holds few transitions as fine as the ones that finish a reach.
base: ../paper/ego_decay
algo.action_noise_schedule: tolerance
