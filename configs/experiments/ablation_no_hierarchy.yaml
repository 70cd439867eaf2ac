# sadrl experiment ablation_no_hierarchy
description: >-
  Without the hierarchy: A2C and PPO controlling steering rate and acceleration directly (a
  TanhNormal actor on the plain env, no pilot, no shield) on the overfitting scenario, 10^6 frames
  each as in the paper, beside hierarchical A2C with the same budget; ten seeds of each row.
paper: {"A2C, continuous control": "off-road near 100 %, no goal reached", "PPO, continuous control": "off-road near 100 %, no goal reached"}
sets:
  one-a: {sizes: {A: [1, 1]}, seed: 0}
baselines: [maintain, random]
evaluate:
  the scenario: {set: one-a, split: train}
runs:
  - label: A2C, continuous control
    algo: a2c
    seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
    overrides: &flat [scenarios.source=@one-a, scenarios.test_split=train, env.batch_size=128, env.compile=false,
                      collector.frames_per_batch=2048, collector.total_frames=1000000, eval.interval_frames=250000,
                      checkpoint.interval_frames=250000, hierarchy=false, threads=2]
  - label: PPO, continuous control
    algo: ppo
    seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
    overrides: *flat
  - label: A2C, hierarchical
    algo: a2c
    seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
    overrides: [scenarios.source=@one-a, scenarios.test_split=train, env.batch_size=128, env.compile=false,
                collector.frames_per_batch=2048, collector.total_frames=1000000, eval.interval_frames=250000,
                checkpoint.interval_frames=250000, threads=2]
