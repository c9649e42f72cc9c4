"""Offline training of the CTR reaching policies: configs, DDPG + HER runs, export,
evaluation, path following, diagnosis and declarative experiments (``ctr-experiment``).

Installed editable by ``make setup``; its console scripts (``ctr-train``, ``ctr-evaluate``, ...)
work from the repository root, where the configs, experiment specs and results live.
"""
