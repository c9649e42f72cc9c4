# Tuned, larger: ego_decay_annealed (exploration noise shrinking with the goal tolerance)
# with the authors' successor's network ([256, 256, 256]) and 1,000,000 steps. Why: the
# annealed run's success stays near 0.8 from 300k to 500k with a tail of far-off episodes
# whose smallest error is already > 14 mm (the policy heads for the wrong region; see
# ctr-diagnose), which more capacity and more data may close; the curriculum is
# unchanged (1 mm from 200k on).
base: ego_decay_annealed
total_steps: 1000000
algo.net_arch: [256, 256, 256]
