# Tuned, a curriculum that ends tighter than the task: ego_decay_annealed_fine_noise.yaml with
# the decay curriculum going down to 0.5 mm instead of 1 mm (the noise following it to 0.025 x
# the authors' std). Evaluations keep Table II's 1 mm.
# Why: the sparse reward does not tell a landing 0.1 mm off from one 0.9 mm off, and under
# Table II's first-entry ending the fine-noise policies' successes end about 0.65 mm off on
# average (a uniform landing in the 1 mm ball would give 0.75 mm), which makes about 0.6 mm
# of their mean error. Fine-tunes at 0.5 and 0.7 mm from a finished 1 mm run lost their tail
# before their landings got deeper; this tries it from the start.
base: ego_decay_annealed_fine_noise
seed: 1
env.final_tolerance: 0.0005
algo.action_noise_min_scale: 0.025
