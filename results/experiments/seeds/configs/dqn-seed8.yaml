seed: 8
device: cpu
threads: 2
scenarios:
  source: /root/.cache/sadrl/experiments/paper-d1561d4811
  train_split: train
  test_split: test
  kinds:
  - A
  - B
  - cutout
  count: null
  test_source: /root/.cache/sadrl/experiments/paper-d1561d4811
  stream_workers: null
env:
  vehicle:
    length: 4.508
    width: 1.61
    a: 1.1561957064
    b: 1.4227170936
    steer_min: -1.066
    steer_max: 1.066
    steer_rate_min: -0.4
    steer_rate_max: 0.4
    v_min: -13.9
    v_max: 50.8
    v_switch: 7.319
    a_max: 11.5
  reward:
    goal_reached: 1.0
    collision: -1.0
    timeout: -1.0
    standstill: -1.0
    offroad: -1.0
    progress: 0.0
    lane_centre: 0.0
  standstill_speed: 0.5
  standstill_time: 3.0
  sensor_range: 100.0
  allow_reverse: false
  invalid_action: raise
  compile: true
  neighbor_motion: false
  reactive:
    vehicles: 0
    switch_decel: 3.0
    time_headway: 1.0
    min_gap: 2.0
    max_accel: 2.0
    comfort_decel: 3.0
    max_decel: 8.0
    lateral_margin: 0.3
    catch_up: 3.0
    max_catch_up: 5.0
  batch_size: 256
options:
  accelerations:
  - 1.5
  - 0.0
  - -3.5
  - -8.0
  lane_change_duration: 4.0
  lateral_frequency: 1.5
  lateral_damping: 0.9
  steering_time_constant: 0.1
  lane_change_speed: 15.0
  stop_speed: 8.0
  lateral_speed: 5.0
  decision_period: 1.0
  decide_when_lane_opens: false
shield:
  min_gap: 5.0
  min_ttc: 3.0
  min_lane_change_speed: 8.0
  horizon: 3.0
  enabled: true
  lead_decel: 8.0
  reaction_time: 0.1
  stop_within_sight: false
  max_speed: 0.0
  cut_in_horizon: 0.0
  return_hold: 0.0
collector:
  frames_per_batch: 2048.0
  total_frames: 1000000.0
optim:
  lr: 0.0005
  max_grad_norm: 10.0
logger:
  backend: csv
  project: sadrl
  name: dqn
  dir: /work/main/results/experiments/seeds/runs
  window: 500
  group: null
  video: true
  video_scenario: 0
eval:
  interval_frames: 2000000.0
checkpoint:
  interval_frames: 250000.0
  path: /work/main/results/experiments/seeds/checkpoints/dqn-seed8.pt
resume: null
network:
  hidden:
  - 64
  - 64
  safety_features: false
explore:
  eps_init: 1.0
  eps_end: 0.05
  annealing_frames: 250000.0
buffer:
  size: 200000.0
  batch_size: 512
  learn_start: 10000.0
loss:
  gamma: 0.99
  double_dqn: true
  target_tau: 0.005
  updates_per_batch: 4
