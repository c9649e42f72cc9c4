# Tuned, fine-tune with twice the updates: ego_decay_fine_tune.yaml (same source run and
# checkpoint, same learning rate) with two gradient steps per env step of the two envs
# (a replay ratio of 1 instead of 0.5).
# Why: the critic overestimates where the actor stalls; more updates should fit it to its targets.
#   ctr-train --config training/configs/ablations/ego_decay_replay_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
base: ego_decay_fine_tune
total_steps: 300000
algo.gradient_steps: 2
