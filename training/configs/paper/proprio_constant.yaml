# Table II: proprioceptive joints, constant goal-tolerance curriculum (paper settings, DDPG + HER).
base: ego_decay
env.representation: proprioceptive
env.curriculum: constant
