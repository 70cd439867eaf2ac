# sadrl experiment seeds
description: >-
  The algorithm comparison: A2C, PPO, DQN and QR-DQN at their own defaults (configs/trainers/) on
  the embedded default set, 10^6 frames each (the paper's budget), three seeds each. Each policy is
  evaluated on every test scenario of the default set and on the fresh test sets of the
  generalisation experiment (seed 20261220, used nowhere else: 100 scenarios per type A, B, cut-out).
paper: {}
sets:
  fresh: {sizes: {A: [0, 100], B: [0, 100], cutout: [0, 100]}, seed: 20261220}
baselines: [maintain, random, rule-based]
evaluate:
  all test scenarios: {set: default}
  A (fresh): {set: fresh, kinds: [A]}
  B (fresh): {set: fresh, kinds: [B]}
  cutout (fresh): {set: fresh, kinds: [cutout]}
runs:
  - {label: A2C, algo: a2c, seeds: [0, 1, 2]}
  - {label: PPO, algo: ppo, seeds: [0, 1, 2]}
  - {label: DQN, algo: dqn, seeds: [0, 1, 2]}
  - {label: QR-DQN, algo: qrdqn, seeds: [0, 1, 2]}
