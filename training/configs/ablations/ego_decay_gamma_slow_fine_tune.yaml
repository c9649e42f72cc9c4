# Tuned, fine-tune with gamma 0.98 at a slower pace: ego_decay_gamma_fine_tune.yaml (same source
# run and checkpoint, gamma 0.98) at 3e-5, under a third of its learning rate.
# Why: the gamma fine-tune drifts off after its first snapshots; a smaller step should keep what
# the first updates gain.
#   ctr-train --config training/configs/ablations/ego_decay_gamma_slow_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
base: ego_decay_gamma_fine_tune
algo.learning_rate: 3.0e-05
