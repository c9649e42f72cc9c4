# Table II: egocentric joints, constant goal-tolerance curriculum (paper settings, DDPG + HER).
base: ego_decay
env.curriculum: constant
