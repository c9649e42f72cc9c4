# Tuned, from scratch with the longer horizon: ego_decay_annealed_fine_noise.yaml with gamma
# 0.98 instead of the authors' 0.95, from the first step.
# Why: gamma 0.98 is what cut the far-off tail in the fine-tune (ego_decay_gamma_fine_tune.yaml);
# this asks whether the whole run learns the far reaches better with it, without a source run.
#   ctr-train --config training/configs/ablations/ego_decay_gamma.yaml --seed 1
base: ego_decay_annealed_fine_noise
seed: 1
algo.gamma: 0.98
