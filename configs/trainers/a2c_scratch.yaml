# A2C from scratch, the paper's: python -m sadrl.trainers.a2c --config-name a2c_scratch [key=value ...]
# (Hydra; e.g. collector.total_frames=1e6 logger.backend=csv). The high level decides at option level
# (options.decision_period); no warm start. A2C's choices; every other key and its default is in
# the schema, sadrl.trainers.config.A2CConfig (`python -m sadrl.trainers.a2c --help` lists them all).
defaults:
  - a2c_schema
  - override hydra/help: trainer
  - _self_
loss:
  gamma: 0.99
  gae_lambda: 0.95
  entropy_coeff: 0.01
  critic_coeff: 0.5
  critic_steps: decisions # decisions: the critic learns at decision steps like the actor | all: at every step
  normalize_advantage: false # true: each batch's advantages scaled to mean 0, std 1 before the policy gradient
optim:
  lr: 0.0007
  max_grad_norm: 0.5
checkpoint:
  path: checkpoints/a2c-scratch.pt
