# One GPU: python -m sadrl.trainers.a2c --config-name a2c_gpu [key=value ...]
# The simulator, pilot and shield batch on the device; larger batches keep it busy. 16 384
# sub-envs x 16 steps per update; the paper's 1M frames take a few updates, so 20M is the default.
defaults:
  - a2c_scratch
  - _self_
device: cuda
threads: 4
env:
  batch_size: 16384
collector:
  frames_per_batch: 262144
  total_frames: 20000000
eval:
  interval_frames: 2000000
checkpoint:
  interval_frames: 2000000
  path: checkpoints/a2c-gpu.pt
