#!/usr/bin/env bash
# Study 1, Tables 1-3: PSNR / SSIM of the shipped prediction models on 100 fresh random pick-and-places
# (HLPickPlaceRandom-v1 seeds 6000-6099: no shipped model trained on them), and the per-frame figure.
set -euo pipefail
python -m hl_tasks.collect_demos --env HLPickPlaceRandom-v1 --policy random --num-episodes 100 --seed 6000 --num-procs 2 \
    --out runs/data/random_test100 --resume
for m in predictive cvae babbling copy; do
  python -m policies.eval_prediction --ckpt $m --data runs/data/random_test100 --split all --out docs/results/prediction/$m.json --strips 2
done
python -m policies.report
