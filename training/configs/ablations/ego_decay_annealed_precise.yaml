# Tuned, a curriculum that ends tighter than the task: ego_decay_annealed_fine_noise.yaml with the
# decay curriculum going down to 0.5 mm instead of 1 mm (the noise following it to 0.025 x the
# authors' std).
# Why: the sparse reward does not tell a deep landing from a shallow one; evaluations keep 1 mm.
base: ego_decay_annealed_fine_noise
seed: 1
env.final_tolerance: 0.0005
algo.action_noise_min_scale: 0.025
