# sadrl experiment generalisation
description: >-
  The generalisation table: A2C trained on each training set of the embedded default set (A only,
  B only, cut-out only, all three, real-road-like naturalistic traffic only, all three with 20 %
  easy scenarios (WES), WES plus naturalistic traffic), 10^6 frames each (the paper's budget), each
  evaluated once on every test scenario of A, B, cut-out and naturalistic traffic. The real-road
  column is simulated naturalistic traffic (IDM/MOBIL), not recordings: a fresh machine has none.
# The paper's G (%), row by row against ours: its training sets had 1000 scenarios per type (A, B,
# cut-out; "full" = all three), its real-road set 300 highD recordings, its test sets 200 per type;
# its real-road column is highD recordings, ours simulated naturalistic traffic.
paper:
  maintain: {A: 0.0, B: 0.0, cutout: 0.0, real-road (naturalistic): 92.0}
  random: {A: 53.0, B: 46.0, cutout: 24.5, real-road (naturalistic): 64.0}
  A only: {A: 95.5, B: 57.5, cutout: 56.5, real-road (naturalistic): 70.0}
  B only: {A: 62.5, B: 69.5, cutout: 25.5, real-road (naturalistic): 68.0}
  cut-out only: {A: 62.5, B: 56.0, cutout: 61.5, real-road (naturalistic): 68.0}
  A + B + cut-out: {A: 74.5, B: 65.5, cutout: 54.0, real-road (naturalistic): 70.0}
  real-road only: {A: 52.0, B: 61.5, cutout: 16.0, real-road (naturalistic): 88.0}
  WES: {A: 86.0, B: 68.0, cutout: 60.0, real-road (naturalistic): 76.0}
  WES + real-road: {A: 94.5, B: 69.5, cutout: 75.0, real-road (naturalistic): 82.0}
sets:
  wes: {sizes: {A: [30, 10], B: [30, 10], cutout: [30, 10], naturalistic: [30, 10]}, seed: 0, easy_share: 0.2}
baselines: [maintain, random, rule-based]
evaluate:
  A: {set: default, kinds: [A]}
  B: {set: default, kinds: [B]}
  cutout: {set: default, kinds: [cutout]}
  real-road (naturalistic): {set: default, kinds: [naturalistic]}
runs:
  - {label: A only, algo: a2c, overrides: ["scenarios.kinds=[A]", threads=2]}
  - {label: B only, algo: a2c, overrides: ["scenarios.kinds=[B]", threads=2]}
  - {label: cut-out only, algo: a2c, overrides: ["scenarios.kinds=[cutout]", threads=2]}
  - {label: A + B + cut-out, algo: a2c, overrides: ["scenarios.kinds=[A,B,cutout]", threads=2]}
  - {label: real-road only, algo: a2c, overrides: ["scenarios.kinds=[naturalistic]", threads=2]}
  - {label: WES, algo: a2c, overrides: [scenarios.source=@wes, "scenarios.kinds=[A,B,cutout]", threads=2]}
  - {label: WES + real-road, algo: a2c, overrides: [scenarios.source=@wes, threads=2]}
