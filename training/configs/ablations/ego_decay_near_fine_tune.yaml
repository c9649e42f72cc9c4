# Tuned, fine-tune with near goals: ego_decay_fine_tune.yaml (same source run and checkpoint,
# same learning rate) where a third of the training episodes get a goal within 5 tolerances
# (5 mm) of the tip: where the shipped policy's stalls end (1-5 mm off, over half its
# failures).
#   ctr-train --config training/configs/ablations/ego_decay_near_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
# Why: the shipped policy's critic overestimates in the states where it stalls near the
# goal, where the buffer holds few transitions.
base: ego_decay_fine_tune
total_steps: 300000
goal_sampling.near_goal_fraction: 0.3
goal_sampling.near_goal_radius: 5.0
