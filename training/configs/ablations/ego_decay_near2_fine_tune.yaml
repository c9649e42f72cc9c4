# Tuned, fine-tune with near goals: ego_decay_fine_tune.yaml (same source run and checkpoint,
# same learning rate) where half of the training episodes get a goal within 2 tolerances
# (2 mm) of the tip: the robust near-goal recipe's values (ego_decay_robust_near.yaml).
#   ctr-train --config training/configs/ablations/ego_decay_near2_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
# Why: the shipped policy's critic overestimates in the states where it stalls near the
# goal, where the buffer holds few transitions.
base: ego_decay_fine_tune
total_steps: 300000
goal_sampling.near_goal_fraction: 0.5
