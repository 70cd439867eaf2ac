# sadrl experiment overfitting
description: >-
  The overfitting test: DQN, QR-DQN, PPO and A2C trained and tested on one type A scenario (the
  lead brakes; built with seed 0; maintain fails it), 200,000 frames each as in the paper, ten seeds
  each.
paper: {A2C: "G above 95 %, collisions below 5 %", PPO: "G below 1 %, collisions above 95 %",
        DQN: "G below 45 %, collisions above 55 %", QR-DQN: "G below 1 %, collisions above 90 %"}
sets:
  one-a: {sizes: {A: [1, 1]}, seed: 0}
baselines: [maintain, random]
evaluate:
  the scenario: {set: one-a, split: train}
runs:
  - label: A2C
    algo: a2c
    seeds: &ten [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
    overrides: &onpolicy [scenarios.source=@one-a, scenarios.test_split=train, env.batch_size=128, env.compile=false,
                          collector.frames_per_batch=2048, collector.total_frames=200000, eval.interval_frames=50000,
                          checkpoint.interval_frames=100000]
  - label: PPO
    algo: ppo
    seeds: *ten
    overrides: *onpolicy
  - label: DQN
    algo: dqn
    seeds: *ten
    overrides: &offpolicy [scenarios.source=@one-a, scenarios.test_split=train, env.batch_size=64, env.compile=false,
                           collector.frames_per_batch=512, collector.total_frames=200000, eval.interval_frames=50000,
                           checkpoint.interval_frames=100000, buffer.learn_start=5000, buffer.size=100000,
                           buffer.batch_size=256, loss.updates_per_batch=2, explore.annealing_frames=100000]
  - label: QR-DQN
    algo: qrdqn
    seeds: *ten
    overrides: *offpolicy
