# The paper's robust policy: ego_decay trained with the paper's sensor noise.
base: ego_decay
env.noise: paper
