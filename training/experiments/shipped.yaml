# The recipe of both shipped policies, on three training seeds: each trains its source config
# from scratch, fine-tunes it from its last checkpoint and replay buffer, exports the
# fine-tune's snapshot with the lowest mean error on the selection episodes (seed 1000, not a
# report seed), and reports it on Table II's episodes (seed 0, random starts), the paper's
# line and circle, and the noisy circle. The policy shipped of each trial is the seed whose
# selection figure is lowest (ctr-experiment report names it); the report seeds do not choose.
name: shipped
seeds: [0, 1, 2]
cpus_per_trial: 1
snapshot_every: 25000
selection: {seed: 1000, episodes: 200}
evaluations:
  - {stage: table2, episodes: 1000, seeds: [0]}
  - {stage: table2_noisy, episodes: 1000, seeds: [0], noise: paper}
  - {stage: line, path: line}
  - {stage: circle, path: circle}
  - {stage: circle_noisy, path: circle, noise: paper}
trials:
  - name: ego_decay
    config: training/configs/shipped/ego_decay_source.yaml
    fine_tune: {config: training/configs/shipped/ego_decay.yaml}
  - name: ego_decay_robust
    config: training/configs/shipped/ego_decay_robust_source.yaml
    fine_tune: {config: training/configs/shipped/ego_decay_robust.yaml}
