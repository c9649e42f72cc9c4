base: ego_decay_robust_near
name: ego_decay_robust_near_fine_tune
fine_tunes: ego_decay_robust_near
total_steps: 300000
seed: 1
env.curriculum: constant
algo.learning_rate: 1.0e-4
algo.learning_starts: 0
