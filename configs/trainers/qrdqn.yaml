# python -m sadrl.trainers.qrdqn [key=value ...]  (Hydra; e.g. collector.total_frames=1e6 logger.backend=csv)
# QR-DQN's choices; every other key and its default is in the schema, sadrl.trainers.config.QRDQNConfig
# (`python -m sadrl.trainers.qrdqn --help` lists them all).
defaults:
  - qrdqn_schema
  - override hydra/help: trainer
  - _self_
explore:
  eps_init: 1.0          # epsilon-greedy over the allowed options
  eps_end: 0.05
  annealing_frames: 250000
buffer:
  size: 200000           # frames in the replay buffer (not saved in checkpoints)
  batch_size: 512
  learn_start: 10000     # frames collected before the first update (again after a resume)
loss:
  gamma: 0.99
  kappa: 1.0             # quantile Huber threshold
  target_tau: 0.005      # soft target update per gradient step
  updates_per_batch: 4
network:
  quantiles: 32          # quantiles per option
optim:
  lr: 0.0005
  max_grad_norm: 10.0
checkpoint:
  path: checkpoints/qrdqn.pt
