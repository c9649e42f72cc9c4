base: ego_decay
name: ego_decay_robust
env.noise: paper
