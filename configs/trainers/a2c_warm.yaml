# A2C from the rule-based driver: python -m sadrl.trainers.a2c --config-name a2c_warm [key=value ...]
# The actor and critic are first fitted to 200,000 frames of the rule-based driver's decisions
# (pretrain.*), the flat policy decides at every step (as the teacher does), and A2C then trains
# at a seventh of the default learning rate. Measured on fresh test sets (README: "A warm start
# from the rule-based driver"): above the rule-based driver on type A, below it on cut-out.
defaults:
  - a2c_scratch
  - _self_
options:
  decision_period: 0.1
pretrain:
  teacher: rule-based
optim:
  lr: 0.0001
checkpoint:
  path: checkpoints/a2c-warm.pt
