# sadrl experiment seeds
description: >-
  The algorithm comparison at the paper's scale: A2C, PPO, DQN and QR-DQN at their own defaults
  (configs/trainers/), each trained from scratch on the 3000 training scenarios of the
  generalisation experiment's "A + B + cut-out" row (1000 per type A, B, cut-out, built with seed
  0), 10^6 frames each (the paper's budget), ten seeds each. Every policy is evaluated once on
  every test scenario: 200 per type A, B, cut-out and 200 of naturalistic IDM/MOBIL traffic (seed
  0, drawn apart from the training scenarios), the fresh A, B, cut-out sets (seed 20270101, used
  for no training or tuning, 200 per type), and all 68 egos of the held-out CommonRoad recordings
  (split by recording, split seed 1) with the other vehicles replaying their recordings.
# The paper reports no table for this; its words.
paper:
  A2C: "with DQN, the more consistent learner over seeds (hierarchy and diverse data)"
  DQN: "with A2C, the more consistent learner over seeds (hierarchy and diverse data)"
sets:
  paper: {sizes: {A: [1000, 200], B: [1000, 200], cutout: [1000, 200], naturalistic: [0, 200]}, seed: 0}
  fresh: {sizes: {A: [0, 200], B: [0, 200], cutout: [0, 200]}, seed: 20270101}
  real_all: {from: ../shared/scenarios/commonroad, test_share: 0.3, seed: 1}
baselines: [maintain, random, rule-based, search]
evaluate:
  A: {set: paper, kinds: [A]}
  B: {set: paper, kinds: [B]}
  cutout: {set: paper, kinds: [cutout]}
  naturalistic: {set: paper, kinds: [naturalistic]}
  A (fresh): {set: fresh, kinds: [A]}
  B (fresh): {set: fresh, kinds: [B]}
  cutout (fresh): {set: fresh, kinds: [cutout]}
  real-road (all egos): {set: real_all}
# Every run: the training-time test only at the end (eval.interval_frames), on the paper set's test split.
runs:
  - {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], label: A2C, algo: a2c, overrides: &full [scenarios.source=@paper, "scenarios.kinds=[A,B,cutout]", scenarios.test_source=@paper, eval.interval_frames=2000000, threads=2]}
  - {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], label: PPO, algo: ppo, overrides: *full}
  - {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], label: DQN, algo: dqn, overrides: *full}
  - {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], label: QR-DQN, algo: qrdqn, overrides: *full}
