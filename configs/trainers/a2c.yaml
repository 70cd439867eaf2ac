# python -m sadrl.trainers.a2c [key=value ...]  (Hydra; e.g. seed=3 collector.total_frames=4e5)
# The default run: A2C from a clone of the best-option teacher (`--config-name a2c_scratch`: A2C from
# scratch, the paper's; every key and its default: `--help`, sadrl.trainers.config.A2CConfig).
# In each training scenario the teacher asks, at every step, for the first constant option that
# reaches the goal there (keep the lane, change right, change left; maintaining, then accelerating),
# the rule-based driver where none does (pretrain.teacher=best-option). The actor and critic are
# fitted to 200,000 frames of it, then to two DAgger rounds (the clone drives, the teacher labels
# the states it reaches); A2C then trains from the clone for 200,000 frames at a tenth of its
# learning rate. The flat policy decides at every step, as the teacher does. The shield keeps a
# change back towards the lane just left from starting for 6 s after a change (where the other
# options are as safe): without it the clone weaves; and it watches a lead beside that moves into
# the ego's lane within 2 s as the own lane's lead, from each neighbour's observed lateral speed.
# Measured on fresh test sets (README: "The default run").
defaults:
  - a2c_scratch
  - _self_
options:
  decision_period: 0.1
env:
  neighbor_motion: true
shield:
  return_hold: 6.0
  cut_in_horizon: 2.0
pretrain:
  teacher: best-option
  dagger_rounds: 2
optim:
  lr: 0.0001
collector:
  total_frames: 200000
checkpoint:
  path: checkpoints/a2c.pt
