# Seed sweeps on one machine, seeds side by side in processes (needs `pip install hydra-joblib-launcher`):
#   python -m sadrl.trainers.a2c --multirun --config-name a2c_sweep_local seed=0,1,2,3
# Without the plugin, `--multirun seed=0,1,2,3` with the default config runs the seeds one after another.
defaults:
  - a2c
  - override hydra/launcher: joblib
  - _self_
threads: 1               # one core per seed
checkpoint:
  path: checkpoints/a2c-seed${seed}.pt   # inside the job's folder, multirun/<date>/<time>/seed<k>/
hydra:
  launcher:
    n_jobs: 2
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: seed${seed}
