# The shipped ego_decay policy, stage 1 of 2 (from scratch): the paper's ego_decay with the
# exploration noise shrinking with the goal tolerance (to a floor of 0.05 of the authors' std)
# and the goal error shown to the networks at 3 mm per unit instead of 10 mm, so that a 1-2 mm
# error is an input of 0.33-0.67 beside joint inputs of order 1.
# Stage 2, shipped/ego_decay.yaml, fine-tunes a run of this one (training/experiments/shipped.yaml).
base: ../paper/ego_decay
seed: 1
algo.action_noise_schedule: tolerance
algo.action_noise_min_scale: 0.05
scaling.error: 0.003
