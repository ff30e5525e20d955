#!/usr/bin/env bash
# Study 1, Table 5: the visual planner (the shipped predictor, then the CVAE as its model) on the four tasks, on the
# test seeds 1000+ with its defaults (M = 100 samples, picks snapped, the tolerant l1 cost). The two bowl cells of
# the predictor row are the same command and seeds as Table 6's visual-planner row (experiments/study1_table6.sh).
# Vanilla visual MPC keeps its earlier row (seeds 0-9): its anchor version is open work (docs/notebook/planning.md).
# SEED=0 N=20 with --opt samples=100 snap=1 cost=l1_tol tolerance=0.05 reproduces the earlier rows.
set -euo pipefail
SEED=${SEED:-1000}; N=${N:-30}; PROCS=${PROCS:-2}
common="--policy visual_planner --episodes $N --seed $SEED --max-steps 3 --num-procs $PROCS --no-videos --resume"
for t in HLRelocate-v1 HLRelocateObstacles-v1 HLPlaceRoundBowl-v1 HLPlaceRectBowl-v1; do
  python -m policies.evaluate $common --env $t --out runs/eval/table5/visual_planner_s$SEED/$t
done
for t in HLRelocate-v1 HLRelocateObstacles-v1 HLPlaceRoundBowl-v1 HLPlaceRectBowl-v1; do
  python -m policies.evaluate $common --env $t --opt ckpt=cvae --out runs/eval/table5/visual_planner_cvae_s$SEED/$t
done
python -m policies.report evaluation runs/eval/table5/*_s$SEED/*/summary.json
