#!/usr/bin/env bash
# Study 1, Table 5: the visual planner (predictor and CVAE as its model) and vanilla visual MPC on the four tasks.
# SEED=0 reproduces the committed rows (measured before the seed rule); SEED=1000 measures on the test seeds.
set -euo pipefail
SEED=${SEED:-0}; N=${N:-20}
for t in HLRelocate-v1 HLRelocateObstacles-v1 HLPlaceRoundBowl-v1 HLPlaceRectBowl-v1; do
  python -m policies.evaluate --policy visual_planner --env $t --episodes $N --seed $SEED --max-steps 3 --threads 1 \
      --opt samples=100 snap=1 cost=l1_tol tolerance=0.05 --out runs/eval/table5/visual_planner_s$SEED/$t --resume
  python -m policies.evaluate --policy visual_planner --env $t --episodes $N --seed $SEED --max-steps 3 --threads 1 \
      --opt samples=100 snap=1 cost=l1_tol tolerance=0.05 ckpt=cvae --out runs/eval/table5/visual_planner_cvae_s$SEED/$t --resume
done
for t in HLRelocate-v1 HLRelocateObstacles-v1 HLPlaceRoundBowl-v1; do
  python -m policies.evaluate --policy visual_mpc --env $t --episodes 10 --seed $SEED --max-low-level-steps 20 --threads 1 \
      --opt samples=64 cost=l1_tol tolerance=0.05 --out runs/eval/table5/visual_mpc_s$SEED/$t --resume
done
python -m policies.report evaluation runs/eval/table5/*/*/summary.json
