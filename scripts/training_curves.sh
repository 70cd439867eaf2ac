#!/usr/bin/env bash
# Training curves on the embedded default set: A2C from scratch (a2c_scratch) with 3 seeds (600k frames each) and DQN with one
# seed (300k frames), logged as CSV under results/training/runs, then drawn by `sadrl plot`.
#   bash scripts/training_curves.sh      (about 15 minutes on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
out=results/training
rm -rf "$out/runs" && mkdir -p "$out"
common=(logger.backend=csv "logger.dir=$out/runs" threads=2 eval.interval_frames=300000)
for seed in 0 1 2; do
  python -m sadrl.trainers.a2c --config-name a2c_scratch seed=$seed collector.total_frames=600000 "${common[@]}" \
    checkpoint.path=/tmp/sadrl-curves/a2c-$seed.pt hydra.run.dir=/tmp/sadrl-curves/hydra-a2c-$seed
done
python -m sadrl.trainers.dqn seed=0 collector.total_frames=300000 "${common[@]}" \
  checkpoint.path=/tmp/sadrl-curves/dqn-0.pt hydra.run.dir=/tmp/sadrl-curves/hydra-dqn-0
sadrl plot "$out"/runs/* -o "$out/curves.png" --title "default set, moving average over the last 500 training episodes"
