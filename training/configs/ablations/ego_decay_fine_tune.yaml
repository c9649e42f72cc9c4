# Tuned, fine-tune: 250,000 more steps of an ego_decay_annealed_fine_noise.yaml run (training
# seed 1) at a fifth of its learning rate, from its 500k checkpoint with its replay buffer.
# Why: its evaluations swing widely once the curriculum ends; a smaller step should hold what it
# learnt. Steps count from 0 here, hence the constant curriculum at the final 1 mm.
#   ctr-train --config training/configs/ablations/ego_decay_fine_tune.yaml \
#       --init-from RUN_OF_THAT_CONFIG_SEED_1 --init-buffer
base: ego_decay_annealed_fine_noise
total_steps: 250000
seed: 1
env.curriculum: constant
algo.learning_rate: 0.0001
algo.learning_starts: 0
fine_tunes: ego_decay_annealed_fine_noise
