# Table II: proprioceptive joints, linear goal-tolerance curriculum (paper settings, DDPG + HER).
base: ego_decay
env.representation: proprioceptive
env.curriculum: linear
