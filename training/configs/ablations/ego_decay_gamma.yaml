# Tuned, from scratch with the longer horizon: ego_decay_annealed_fine_noise.yaml with gamma 0.98
# instead of the authors' 0.95, from the first step.
# Why: gamma 0.98 lets the critic tell the way from further off (ego_decay_gamma_fine_tune.yaml);
# this asks whether a whole run learns the far reaches better with it.
#   ctr-train --config training/configs/ablations/ego_decay_gamma.yaml --seed 1
base: ego_decay_annealed_fine_noise
seed: 1
algo.gamma: 0.98
