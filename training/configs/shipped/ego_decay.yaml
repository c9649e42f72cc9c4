# The shipped ego_decay policy, stage 2 of 2: a fine-tune of a shipped/ego_decay_source.yaml
# run from its last checkpoint and replay buffer, at the final 1 mm tolerance throughout,
# gamma 0.98 and a fifth of the learning rate. The shipped actor is the snapshot of this
# stage picked on the selection episodes (training/experiments/shipped.yaml).
#   ctr-train --config training/configs/shipped/ego_decay.yaml --init-from RUN --init-buffer
base: ego_decay_source
fine_tunes: ego_decay_source
total_steps: 250000
env.curriculum: constant
algo.learning_rate: 0.0001
algo.learning_starts: 0
algo.gamma: 0.98
