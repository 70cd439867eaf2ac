# Seed sweeps on a SLURM cluster, one job per seed (needs `pip install hydra-submitit-launcher`):
#   python -m sadrl.trainers.a2c --multirun --config-name a2c_sweep_slurm seed=0,1,2,3,4,5,6,7,8,9
# Each job trains the paper's 1M frames on one GPU; logs go to wandb (online with a login) or CSV.
defaults:
  - a2c_gpu
  - override hydra/launcher: submitit_slurm
  - _self_
collector:
  total_frames: 1000000
checkpoint:
  path: checkpoints/a2c-seed${seed}.pt   # inside the job's folder, multirun/<date>/<time>/seed<k>/
hydra:
  launcher:
    timeout_min: 120
    cpus_per_task: 8
    gpus_per_node: 1
    tasks_per_node: 1
    mem_gb: 32
    nodes: 1
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: seed${seed}
