# Every stage of shipped.yaml at a few thousand steps, on two seeds: what CI runs end to end
# (through a local Ray instance, and through a cluster's address). Its figures say that the
# pipeline works, not how well a policy reaches.
name: smoke
# A check's rows, not results: kept out of training/results (git-ignored here), so that a
# smoke run leaves the committed page as `ctr-experiment report` regenerates it.
results: training/runs/experiments/smoke/results
seeds: [0, 1]
cpus_per_trial: 1
snapshot_every: 500
selection: {seed: 1000, episodes: 4}
evaluations:
  - {stage: table2, episodes: 6, seeds: [0]}
  - {stage: table2_noisy, episodes: 6, seeds: [0], noise: paper}
  - {stage: circle_noisy, path: circle, noise: paper, n_points: 4, approach_steps: 10}
trials:
  - name: ego_decay
    config: training/configs/shipped/ego_decay_source.yaml
    steps: 1200
    set: {eval.every_steps: 600, eval.episodes: 3, algo.learning_starts: 300,
          algo.subprocess_envs: false, eval.background: false}
    fine_tune:
      config: training/configs/shipped/ego_decay.yaml
      steps: 1000
      set: {eval.every_steps: 500, eval.episodes: 3, algo.subprocess_envs: false,
            eval.background: false}
