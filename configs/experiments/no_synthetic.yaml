# sadrl experiment no_synthetic
description: >-
  The ablation without synthetic scenarios (the paper's highD row): A2C trained only on real-road
  egos of the shared CommonRoad recordings (../shared/scenarios/commonroad, every ego, the
  recordings split 70 / 30 into training and test by recording, seed 0), beside A2C trained on the
  embedded default set (A, B, cut-out and naturalistic traffic), 10^6 frames and three seeds each.
  Both are evaluated on the recordings' test egos and on fresh critical sets built with seed
  20261221, used nowhere else (100 scenarios per type A, B, cut-out).
paper:
  real-road only: {A: 52.0, B: 61.5, cutout: 16.0, real-road (recordings): 88.0}
sets:
  real: {from: ../shared/scenarios/commonroad, test_share: 0.3, seed: 0}
  fresh: {sizes: {A: [0, 100], B: [0, 100], cutout: [0, 100]}, seed: 20261221}
baselines: [maintain, random, rule-based]
evaluate:
  A: {set: fresh, kinds: [A]}
  B: {set: fresh, kinds: [B]}
  cutout: {set: fresh, kinds: [cutout]}
  real-road (recordings): {set: real}
runs:
  - {label: real-road only, algo: a2c, seeds: [0, 1, 2],
     overrides: [scenarios.source=@real, scenarios.test_source=@real, threads=2]}
  - {label: everything, algo: a2c, seeds: [0, 1, 2], overrides: [threads=2]}
