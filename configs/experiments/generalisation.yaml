# sadrl experiment generalisation
description: >-
  The generalisation table at the paper's scale: A2C (from scratch, the paper's) trained on A
  only, B only, cut-out only, all three ("full"), all three with 20 % easy scenarios (WES), the
  real-road egos of the shared CommonRoad recordings only, and WES plus those egos; 1000 training
  scenarios per synthetic type (built with seed 0), 10^6 frames each (the paper's budget), ten
  seeds per row. The recordings (../shared/scenarios/commonroad; free flow: speed change at most
  3 m/s) give 100 egos, split by recording (30 % of the recordings, split seed 1): 70 train egos,
  30 test egos, from highD, exiD and US-101. Every policy is evaluated once on every test scenario:
  200 per type A, B, cut-out and 200 of naturalistic IDM/MOBIL traffic (seed 0, drawn apart from
  the training scenarios), fresh A, B, cut-out sets built with a seed used nowhere else (20270101,
  200 per type), the 30 free-flow test egos, and all 68 egos of the same test recordings (no speed
  filter: there the replayed traffic brakes and changes lanes around the ego), each with the other
  vehicles replaying their recordings and again with up to four reactive followers per episode.
# The paper's G (%), row by row against ours: its training sets had 1000 scenarios per type (A, B,
# cut-out; "full" = all three), its real-road set 300 highD recordings, its test sets 200 per type;
# its real-road column (highD recordings, where maintain reaches 92 %) stands beside ours of all egos
# of the test recordings (the free-flow ones are all solved by maintain).
paper:
  maintain: {A: 0.0, B: 0.0, cutout: 0.0, real-road (all egos): 92.0}
  random: {A: 53.0, B: 46.0, cutout: 24.5, real-road (all egos): 64.0}
  A only: {A: 95.5, B: 57.5, cutout: 56.5, real-road (all egos): 70.0}
  B only: {A: 62.5, B: 69.5, cutout: 25.5, real-road (all egos): 68.0}
  cut-out only: {A: 62.5, B: 56.0, cutout: 61.5, real-road (all egos): 68.0}
  A + B + cut-out: {A: 74.5, B: 65.5, cutout: 54.0, real-road (all egos): 70.0}
  real-road only: {A: 52.0, B: 61.5, cutout: 16.0, real-road (all egos): 88.0}
  WES: {A: 86.0, B: 68.0, cutout: 60.0, real-road (all egos): 76.0}
  WES + real-road: {A: 94.5, B: 69.5, cutout: 75.0, real-road (all egos): 82.0}
sets:
  paper: {sizes: {A: [1000, 200], B: [1000, 200], cutout: [1000, 200], naturalistic: [0, 200]}, seed: 0}
  wes: {sizes: {A: [1000, 0], B: [1000, 0], cutout: [1000, 0]}, seed: 0, easy_share: 0.2}
  fresh: {sizes: {A: [0, 200], B: [0, 200], cutout: [0, 200]}, seed: 20270101}
  real: {from: ../shared/scenarios/commonroad, max_speed_change: 3, test_share: 0.3, seed: 1}
  real_all: {from: ../shared/scenarios/commonroad, test_share: 0.3, seed: 1}
  wes_real: {union: [wes, real]}
baselines: [maintain, random, rule-based, search]
evaluate:
  A: {set: paper, kinds: [A]}
  B: {set: paper, kinds: [B]}
  cutout: {set: paper, kinds: [cutout]}
  naturalistic: {set: paper, kinds: [naturalistic]}
  A (fresh): {set: fresh, kinds: [A]}
  B (fresh): {set: fresh, kinds: [B]}
  cutout (fresh): {set: fresh, kinds: [cutout]}
  real-road (recordings): {set: real}
  real-road (recordings, reactive): {set: real, reactive: 4}
  real-road (all egos): {set: real_all}
  real-road (all egos, reactive): {set: real_all, reactive: 4}
# Every run: the training-time test only at the end (eval.interval_frames), on the paper set's test split.
runs:
  - {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], label: A only, algo: a2c, overrides: [scenarios.source=@paper, "scenarios.kinds=[A]", scenarios.test_source=@paper, eval.interval_frames=2000000, threads=2]}
  - {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], label: B only, algo: a2c, overrides: [scenarios.source=@paper, "scenarios.kinds=[B]", scenarios.test_source=@paper, eval.interval_frames=2000000, threads=2]}
  - {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], label: cut-out only, algo: a2c, overrides: [scenarios.source=@paper, "scenarios.kinds=[cutout]", scenarios.test_source=@paper, eval.interval_frames=2000000, threads=2]}
  - {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], label: A + B + cut-out, algo: a2c, overrides: [scenarios.source=@paper, "scenarios.kinds=[A,B,cutout]", scenarios.test_source=@paper, eval.interval_frames=2000000, threads=2]}
  - {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], label: WES, algo: a2c, overrides: [scenarios.source=@wes, "scenarios.kinds=[A,B,cutout]", scenarios.test_source=@paper, eval.interval_frames=2000000, threads=2]}
  - {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], label: real-road only, algo: a2c, overrides: [scenarios.source=@real, scenarios.test_source=@paper, eval.interval_frames=2000000, threads=2]}
  - {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], label: WES + real-road, algo: a2c, overrides: [scenarios.source=@wes_real, scenarios.test_source=@paper, eval.interval_frames=2000000, threads=2]}
