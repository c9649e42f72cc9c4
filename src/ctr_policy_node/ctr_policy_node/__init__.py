"""Tip-position controller node: a learned DDPG actor or a Jacobian baseline."""
