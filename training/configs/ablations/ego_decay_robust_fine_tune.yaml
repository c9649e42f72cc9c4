# Robust, fine-tune: the shipped ego-decay policy's run (ego_decay_annealed_fine_noise.yaml,
# training seed 1), from its 500k checkpoint's networks (not its noise-free replay buffer),
# trained on for 250,000 steps in the noise-induced env with the reward on the true tip (as
# the shipped robust policy's config), at a fifth of the learning rate:
#   ctr-train --config training/configs/ablations/ego_decay_robust_fine_tune.yaml \
#       --init-from RUN_OF_THAT_CONFIG_SEED_1
# Why: the robust runs trained from scratch never reach as precisely as the non-robust one;
# starting from an actor that reaches, the noisy roll-outs only have to teach it the noise.
# Steps count from 0 here, so the curriculum is constant (the final 1 mm throughout) and the
# exploration noise is the source's at 1 mm (0.05 x: tolerance over the 20 mm initial one).
base: ego_decay_fine_tune
env.noise: paper
env.reward_on_true_tip: true
algo.learning_starts: 1000
