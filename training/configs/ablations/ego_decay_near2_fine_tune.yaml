# Tuned, fine-tune with near goals: ego_decay_fine_tune.yaml (same source run and checkpoint,
# same learning rate) where half of the training episodes get a goal within 2 tolerances
# (2 mm) of the tip.
# Why: near the goal, where the actor stalls, the critic overestimates and the buffer holds little.
#   ctr-train --config training/configs/ablations/ego_decay_near2_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
base: ego_decay_fine_tune
total_steps: 300000
goal_sampling.near_goal_fraction: 0.5
