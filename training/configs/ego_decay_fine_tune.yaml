# Tuned, fine-tune: 250,000 more steps of the shipped ego-decay policy's run
# (ego_decay_annealed_fine_noise.yaml, training seed 1) at a fifth of its learning rate, from
# its 500k checkpoint with its replay buffer:
#   train.py --config training/configs/ego_decay_fine_tune.yaml \
#       --init-from RUN_OF_THAT_CONFIG_SEED_1 --init-buffer
# Why: its periodic evaluations swing between 1.1 and 45 mm after the curriculum ends, so the
# 500k actor is one draw from a wide spread; a smaller step should hold what it learnt.
# Steps count from 0 here, so the curriculum is constant (the final 1 mm throughout) and the
# exploration noise is the source's at 1 mm (0.05 x: tolerance over the 20 mm initial one).
name: ego_decay_fine_tune
fine_tunes: ego_decay_annealed_fine_noise
total_steps: 250000
seed: 1
env:
  representation: egocentric
  curriculum: constant
  initial_tolerance: 0.020
  final_tolerance: 0.001
  curriculum_steps: 200000
algo:
  n_envs: 2
  learning_rate: 1.0e-4
  learning_starts: 0
  action_noise_schedule: tolerance
  action_noise_min_scale: 0.05
