# Tuned, fine-tune with near goals: ego_decay_fine_tune.yaml (same source run and checkpoint,
# same learning rate) where a third of the training episodes get a goal within 5 tolerances
# (5 mm) of the tip, where the source policy's stalls end.
# Why: near the goal, where the actor stalls, the critic overestimates and the buffer holds little.
#   ctr-train --config training/configs/ablations/ego_decay_near_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
base: ego_decay_fine_tune
total_steps: 300000
goal_sampling.near_goal_fraction: 0.3
goal_sampling.near_goal_radius: 5.0
