# Robust, fine-tune: an ego_decay_annealed_fine_noise.yaml run (training seed 1), from its 500k
# checkpoint's networks (not its noise-free replay buffer), trained on for 250,000 steps in the
# noise-induced env with the reward on the true tip, at a fifth of the learning rate.
# Why: from an actor that already reaches, the noisy roll-outs only have to teach it the noise.
#   ctr-train --config training/configs/ablations/ego_decay_robust_fine_tune.yaml \
#       --init-from RUN_OF_THAT_CONFIG_SEED_1
base: ego_decay_fine_tune
env.noise: paper
env.reward_on_true_tip: true
algo.learning_starts: 1000
