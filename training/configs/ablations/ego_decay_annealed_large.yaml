# Tuned, larger: ego_decay_annealed (exploration noise shrinking with the goal tolerance) with the
# authors' successor's network ([256, 256, 256]) and 1,000,000 steps.
# Why: the annealed run levels off with a tail of episodes that head for the wrong region, which
# more capacity and more data may close; the curriculum is unchanged.
base: ego_decay_annealed
total_steps: 1000000
algo.net_arch: [256, 256, 256]
