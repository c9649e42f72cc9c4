# Table II: proprioceptive joints, decay goal-tolerance curriculum (paper settings, DDPG + HER).
base: ego_decay
env.representation: proprioceptive
