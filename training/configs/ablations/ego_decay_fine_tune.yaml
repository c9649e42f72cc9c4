# Tuned, fine-tune: 250,000 more steps of the shipped ego-decay policy's run
# (ego_decay_annealed_fine_noise.yaml, training seed 1) at a fifth of its learning rate, from
# its 500k checkpoint with its replay buffer:
#   ctr-train --config training/configs/ablations/ego_decay_fine_tune.yaml \
#       --init-from RUN_OF_THAT_CONFIG_SEED_1 --init-buffer
# Why: its periodic evaluations swing between 1.1 and 45 mm after the curriculum ends, so the
# 500k actor is one draw from a wide spread; a smaller step should hold what it learnt.
# Steps count from 0 here, so the curriculum is constant (the final 1 mm throughout) and the
# exploration noise is the source's at 1 mm (0.05 x: tolerance over the 20 mm initial one).
base: ego_decay_annealed_fine_noise
total_steps: 250000
seed: 1
env.curriculum: constant
algo.learning_rate: 0.0001
algo.learning_starts: 0
fine_tunes: ego_decay_annealed_fine_noise
