# Tuned, fine-tune with slower target networks: ego_decay_gamma_fine_tune.yaml (same source config,
# learning rate and gamma) with tau 0.005 (SB3's default) instead of the authors' 0.05.
# Why: at tau 0.05 the targets follow the critic within about 20 updates, so its errors feed back
# into its own targets; a tenth of that should steady critic and actor.
#   ctr-train --config training/configs/ablations/ego_decay_gamma_tau_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
base: ego_decay_gamma_fine_tune
total_steps: 150000
checkpoint_every: 10000
algo.tau: 0.005
