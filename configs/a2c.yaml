# python -m sadrl.trainers.a2c [key=value ...]  (Hydra; e.g. collector.total_frames=1e6 logger.backend=csv)
seed: 0
device: cpu
threads: 1
scenarios:
  source: default        # default (the embedded set, built on first use) | random | a set folder
  train_split: train
  test_split: test
  kinds: null            # a list keeps those scenario types of the set, e.g. [A, B, cutout]
  count: null            # the first scenarios of each split only (e.g. 1: the overfitting test)
env:
  batch_size: 256
  compile: true          # torch.compile the env core, the pilot and the shield (half a minute to compile)
hierarchy: true          # false: continuous control of the env, no pilot, no shield (the ablation)
options:                 # what the options mean (sadrl.modules.options.OptionConfig)
  accelerations: [1.5, 0.0, -3.5, -8.0]  # accelerate, maintain, brake, hard brake [m/s^2]
  lane_change_duration: 4.0  # [s]
  decision_period: 1.0   # [s] an option other than a lane change runs this long; 0.1 (one step): decide every step
shield:                  # sadrl.modules.shield.ShieldConfig
  enabled: true          # false: the ablation without the shield
  min_gap: 5.0           # [m] gap kept ahead and behind in a target lane
  min_ttc: 3.0           # [s] time to collision kept in a target lane
  min_lane_change_speed: 8.0  # [m/s]
  horizon: 3.0           # [s] prediction horizon of the longitudinal rule
collector:
  frames_per_batch: 2048  # batch_size x steps per update: 8 steps, 489 updates in 10^6 frames
  total_frames: 1000000
loss:
  gamma: 0.99
  gae_lambda: 0.95
  entropy_coeff: 0.01
  critic_coeff: 0.5
  critic_steps: decisions # decisions: the critic learns at decision steps like the actor | all: at every step
optim:
  lr: 0.0007
  max_grad_norm: 0.5
network:
  hidden: [64, 64]
logger:
  backend: wandb         # wandb (offline unless logged in and WANDB_MODE=online) | csv | none
  project: sadrl
  name: null             # run names <name>__seed<k>__<time> (default: the algorithm)
  dir: runs
  window: 500            # episodes in the moving averages of the termination shares
eval:
  interval_frames: 250000
checkpoint:
  interval_frames: 250000
  path: checkpoints/a2c.pt
resume: null             # a checkpoint to continue from
