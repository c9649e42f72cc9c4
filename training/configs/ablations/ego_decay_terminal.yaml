# Tuned: ego_decay_annealed (exploration noise shrinking with the goal tolerance) plus relabelled
# transitions that end at success (algo.her_terminal_on_success), as the env's episodes do.
# Why: with done = 1 a relabelled success is worth exactly 0, not a bootstrap from goal states the
# critic rarely sees and overvalues where the actor stalls.
base: ego_decay_annealed
algo.her_terminal_on_success: true
