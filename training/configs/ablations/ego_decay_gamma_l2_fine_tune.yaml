# Tuned, fine-tune with a weaker action penalty: ego_decay_gamma_fine_tune.yaml (same source
# config, learning rate and gamma) with action_l2 0.1 instead of the HER paper's 1.0.
# Why: near a goal the Q gain of the last step is about one reward, and at 1.0 the penalty on the
# squared action is of the same order, so it can pay the actor to stop short.
#   ctr-train --config training/configs/ablations/ego_decay_gamma_l2_fine_tune.yaml \
#       --init-from RUN_OF_ego_decay_annealed_fine_noise.yaml_SEED_1 --init-buffer
base: ego_decay_gamma_fine_tune
total_steps: 150000
checkpoint_every: 10000
algo.action_l2: 0.1
