# python -m sadrl.trainers.ppo [key=value ...]  (Hydra; e.g. collector.total_frames=1e6 logger.backend=csv)
# PPO's choices; every other key and its default is in the schema, sadrl.trainers.config.PPOConfig
# (`python -m sadrl.trainers.ppo --help` lists them all).
defaults:
  - ppo_schema
  - override hydra/help: trainer
  - _self_
loss:
  gamma: 0.99
  gae_lambda: 0.95
  entropy_coeff: 0.01
  critic_coeff: 0.5
  critic_steps: decisions # decisions: the critic learns at decision steps like the actor | all: at every step
  normalize_advantage: false # true: each batch's advantages scaled to mean 0, std 1 before the policy gradient
  clip_epsilon: 0.2
  epochs: 4              # passes over each collected batch
  minibatch_size: 4096   # decisions per gradient step
optim:
  lr: 0.0003
  max_grad_norm: 0.5
checkpoint:
  path: checkpoints/ppo.pt
