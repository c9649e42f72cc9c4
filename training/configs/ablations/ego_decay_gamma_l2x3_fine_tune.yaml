# Tuned, fine-tune with a stronger action penalty: ego_decay_gamma_fine_tune.yaml (same source
# config, learning rate and gamma) with action_l2 3.0 instead of the HER paper's 1.0.
# Why: where the actor stalls near a goal it swings across it from step to step, and smaller
# actions should swing less.
#   ctr-train --config training/configs/ablations/ego_decay_gamma_l2x3_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
base: ego_decay_gamma_l2_fine_tune
algo.action_l2: 3.0
