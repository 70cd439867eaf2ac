# sadrl experiment generalisation
description: >-
  The generalisation table: A2C trained on each training set of the embedded default set (A only,
  B only, cut-out only, all three, real-road-like naturalistic traffic only, all three with 20 %
  easy scenarios (WES), WES plus naturalistic traffic), 10^6 frames each (the paper's budget),
  three seeds per row. Each policy is evaluated once on every test scenario of the default set (A,
  B, cut-out and naturalistic traffic, 10 each), on fresh test sets built with a seed used nowhere
  else (20261220: 100 scenarios per type A, B, cut-out), and on the free-flow real-road egos of the
  shared CommonRoad recordings (../shared/scenarios/commonroad, speed change at most 3 m/s, every
  ego a test ego), with the other vehicles replaying their recordings and again with up to four
  reactive followers per episode.
# The paper's G (%), row by row against ours: its training sets had 1000 scenarios per type (A, B,
# cut-out; "full" = all three), its real-road set 300 highD recordings, its test sets 200 per type;
# its real-road column (highD recordings) stands beside ours of the recordings.
paper:
  maintain: {A: 0.0, B: 0.0, cutout: 0.0, real-road (recordings): 92.0}
  random: {A: 53.0, B: 46.0, cutout: 24.5, real-road (recordings): 64.0}
  A only: {A: 95.5, B: 57.5, cutout: 56.5, real-road (recordings): 70.0}
  B only: {A: 62.5, B: 69.5, cutout: 25.5, real-road (recordings): 68.0}
  cut-out only: {A: 62.5, B: 56.0, cutout: 61.5, real-road (recordings): 68.0}
  A + B + cut-out: {A: 74.5, B: 65.5, cutout: 54.0, real-road (recordings): 70.0}
  real-road only: {A: 52.0, B: 61.5, cutout: 16.0, real-road (recordings): 88.0}
  WES: {A: 86.0, B: 68.0, cutout: 60.0, real-road (recordings): 76.0}
  WES + real-road: {A: 94.5, B: 69.5, cutout: 75.0, real-road (recordings): 82.0}
sets:
  wes: {sizes: {A: [30, 10], B: [30, 10], cutout: [30, 10], naturalistic: [30, 10]}, seed: 0, easy_share: 0.2}
  fresh: {sizes: {A: [0, 100], B: [0, 100], cutout: [0, 100]}, seed: 20261220}
  real: {from: ../shared/scenarios/commonroad, max_speed_change: 3, test_share: 1.0}
baselines: [maintain, random, rule-based]
evaluate:
  A: {set: default, kinds: [A]}
  B: {set: default, kinds: [B]}
  cutout: {set: default, kinds: [cutout]}
  naturalistic: {set: default, kinds: [naturalistic]}
  A (fresh): {set: fresh, kinds: [A]}
  B (fresh): {set: fresh, kinds: [B]}
  cutout (fresh): {set: fresh, kinds: [cutout]}
  real-road (recordings): {set: real}
  real-road (recordings, reactive): {set: real, reactive: 4}
runs:
  - {seeds: [0, 1, 2], label: A only, algo: a2c, overrides: ["scenarios.kinds=[A]", threads=2]}
  - {seeds: [0, 1, 2], label: B only, algo: a2c, overrides: ["scenarios.kinds=[B]", threads=2]}
  - {seeds: [0, 1, 2], label: cut-out only, algo: a2c, overrides: ["scenarios.kinds=[cutout]", threads=2]}
  - {seeds: [0, 1, 2], label: A + B + cut-out, algo: a2c, overrides: ["scenarios.kinds=[A,B,cutout]", threads=2]}
  - {seeds: [0, 1, 2], label: real-road only, algo: a2c, overrides: ["scenarios.kinds=[naturalistic]", threads=2]}
  - {seeds: [0, 1, 2], label: WES, algo: a2c, overrides: [scenarios.source=@wes, "scenarios.kinds=[A,B,cutout]", threads=2]}
  - {seeds: [0, 1, 2], label: WES + real-road, algo: a2c, overrides: [scenarios.source=@wes, threads=2]}
