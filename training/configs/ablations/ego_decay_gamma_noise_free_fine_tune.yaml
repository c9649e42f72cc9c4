# Tuned, fine-tune against the stalls: ego_decay_gamma_fine_tune.yaml (same source run and
# checkpoint, learning rate and gamma 0.98) with the second of the two training envs acting with
# the deterministic actor, no exploration noise.
# Why: noise in every episode keeps the actor's own fixed points near a goal out of the buffer,
# so the critic never learns that staying there is worth the floor.
#   ctr-train --config training/configs/ablations/ego_decay_gamma_noise_free_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
base: ego_decay_gamma_fine_tune
algo.noise_free_envs: 1
