# Table II and the robust policy on the paper's settings (training/configs/paper/), three
# training seeds each, 500k steps. Each trial exports its snapshot with the lowest mean error
# on the selection episodes (seed 1000) and reports it on Table II's episodes (seed 0, random
# starts, as the paper), the line and the circle; the robust policy also under the paper's
# sensor noise.
name: paper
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
  - config: training/configs/paper/ego_constant.yaml
  - config: training/configs/paper/ego_linear.yaml
  - config: training/configs/paper/ego_decay.yaml
  - config: training/configs/paper/proprio_constant.yaml
  - config: training/configs/paper/proprio_linear.yaml
  - config: training/configs/paper/proprio_decay.yaml
  - config: training/configs/paper/ego_decay_robust.yaml
