# Table II: egocentric joints, linear goal-tolerance curriculum (paper settings, DDPG + HER).
base: ego_decay
env.curriculum: linear
