# Tuned, fine-tune aimed tighter than the task: ego_decay_gamma_fine_tune.yaml (same source config,
# learning rate and gamma) with a 0.5 mm goal tolerance in training, and the exploration noise
# following it down (0.025 of the authors' std).
# Why: the sparse reward does not tell a deep landing from a shallow one; evaluations keep 1 mm.
#   ctr-train --config training/configs/ablations/ego_decay_gamma_precise_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
base: ego_decay_gamma_fine_tune
total_steps: 150000
checkpoint_every: 10000
env.final_tolerance: 0.0005
algo.action_noise_min_scale: 0.025
