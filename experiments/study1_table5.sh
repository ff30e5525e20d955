#!/usr/bin/env bash
# Study 1, Table 5: the visual planner (the shipped predictor, then the CVAE as its model) on the four tasks, on the
# test seeds 1000+ with its defaults (M = 100 samples, picks snapped, the tolerant l1 cost). The two bowl cells of
# the predictor row are the same command and seeds as Table 6's visual-planner row (experiments/study1_table6.sh).
# Vanilla visual MPC with the simulator as its model (perfect_mpc, the planner's ceiling): visual foresight's
# sequences (5 displacements x 3 repeats, autograsp, full-covariance CEM, 3 iterations), each candidate scored
# after the retreat the goal image assumes. MPC_SAMPLES=200 MPC_ELITES=10 MPC_EXECUTE=1 is the anchor's budget
# (~5 min a decision here); the default is the budget measured in docs/notebook/planning.md. MPC=0 skips it.
# The learned visual MPC keeps its earlier row (seeds 0-9, commit 5907451): its retrained model is open work.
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
if [ "${MPC:-1}" = 1 ]; then
  MPC_N=${MPC_N:-9}; COST=${COST:-l1_goal}
  for i in $(seq 0 $((PROCS - 1))); do
    python -m policies.evaluate --policy perfect_mpc --env HLRelocate-v1 --episodes $MPC_N --seed $SEED --shard $i/$PROCS \
      --max-low-level-steps 40 --no-videos --resume --threads 1 \
      --opt samples=${MPC_SAMPLES:-40} elites=${MPC_ELITES:-5} execute=${MPC_EXECUTE:-3} cost=$COST \
      --out runs/eval/table5/perfect_mpc_${COST}_s$SEED/HLRelocate-v1_$i &
  done
  wait
  python -m policies.evaluate_merge --out runs/eval/table5/perfect_mpc_${COST}_s$SEED/HLRelocate-v1 \
    $(for i in $(seq 0 $((PROCS - 1))); do echo runs/eval/table5/perfect_mpc_${COST}_s$SEED/HLRelocate-v1_$i; done)
fi
python -m policies.report evaluation runs/eval/table5/*_s$SEED/*/summary.json
