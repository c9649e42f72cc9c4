# The shipped ego_decay_robust policy, stage 2 of 2: a fine-tune of a
# shipped/ego_decay_robust_source.yaml run from its last checkpoint and replay buffer, at the
# final 1 mm tolerance throughout and a fifth of the learning rate.
#   ctr-train --config training/configs/shipped/ego_decay_robust.yaml --init-from RUN --init-buffer
base: ego_decay_robust_source
fine_tunes: ego_decay_robust_source
total_steps: 300000
env.curriculum: constant
algo.learning_rate: 0.0001
algo.learning_starts: 0
