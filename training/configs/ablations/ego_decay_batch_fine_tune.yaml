# Tuned, fine-tune with a larger batch: ego_decay_fine_tune.yaml (same source run and checkpoint,
# same learning rate) with batches of 1024 transitions instead of 256.
# Why: the fine-tune's evaluations swing from snapshot to snapshot and its critic overestimates
# where the actor stalls; a quarter of the gradient noise should steady both.
#   ctr-train --config training/configs/ablations/ego_decay_batch_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
base: ego_decay_fine_tune
total_steps: 300000
algo.batch_size: 1024
