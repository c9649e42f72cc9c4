# Tuned, fine-tune with a longer horizon: ego_decay_fine_tune.yaml (same source run and checkpoint,
# same learning rate) with gamma 0.98 instead of the authors' 0.95.
# Why: at 0.95, reaching a goal in 40 steps is worth -17.4 against -20 for never, so far from a
# goal the critic barely tells the way; at 0.98 the same is -27.7 against -50.
#   ctr-train --config training/configs/ablations/ego_decay_gamma_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
base: ego_decay_fine_tune
algo.gamma: 0.98
