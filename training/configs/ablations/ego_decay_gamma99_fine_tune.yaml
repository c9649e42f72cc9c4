# Tuned, fine-tune with a longer horizon still: ego_decay_gamma_fine_tune.yaml with gamma 0.99.
# Why: at 0.99 reaching a goal in 40 steps is worth -33.1 against -100 for never, so the critic
# tells the way from further off still.
#   ctr-train --config training/configs/ablations/ego_decay_gamma99_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
base: ego_decay_fine_tune
algo.gamma: 0.99
