# Tuned: ego_decay_annealed (exploration noise shrinking with the goal tolerance) plus
# relabelled transitions that end at success (algo.her_terminal_on_success), as the env's
# episodes do. Why: at the paper settings most unsuccessful episodes stall 1-4 mm short
# of the goal, where the critic's median value is -2.8 and the true one near the floor,
# -20 (ctr-diagnose);
# with done = 1 a relabelled success is worth exactly 0, not a bootstrap from goal states
# the critic rarely sees.
base: ego_decay_annealed
algo.her_terminal_on_success: true
