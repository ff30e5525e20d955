#!/usr/bin/env bash
# Study 1, Table 5: the visual planner (the shipped predictor, then the CVAE as its model) on the four tasks, on the
# test seeds 1000+ with its defaults (M = 100 samples, picks snapped, the tolerant l1 cost). The two bowl cells of
# the predictor row are the same command and seeds as Table 6's visual-planner row (experiments/study1_table6.sh).
# Vanilla visual MPC with the simulator as its model (perfect_mpc, the planner's ceiling): visual foresight's
# sequences (5 displacements x 3 repeats, autograsp, full-covariance CEM, 3 iterations), each candidate scored
# after the retreat the goal image assumes. MPC_SAMPLES=200 MPC_ELITES=10 MPC_EXECUTE=1 is the anchor's budget
# (~5 min a decision here); the default is the budget measured in docs/notebook/planning.md. MPC=0 skips it,
# PLANNER=0 the visual planner's rows.
# MPC_SEED starts its seeds elsewhere (a later run of more episodes: Table 5 pools seeds 1000-1008 and 1009 so).
# MPC_STEPS (default 40, the floor) is the episode's low-level step budget; another budget gets its own folder.
# The learned visual MPC (VMPC=1): visual foresight's own data (--policy foresight: its candidates, then the retreat
# out of view), the shipped predictor fine-tuned on it with --tail 18 (one candidate and its retreat, the query the
# MPC makes), then visual_mpc with retreat=1 at perfect_mpc's budget on the same seeds (40 low-level steps, whatever
# MPC_STEPS says).
# SEED=0 N=20 with --opt samples=100 snap=1 cost=l1_tol tolerance=0.05 reproduces the earlier rows.
set -euo pipefail
SEED=${SEED:-1000}; N=${N:-30}; PROCS=${PROCS:-2}
common="--policy visual_planner --episodes $N --seed $SEED --max-steps 3 --num-procs $PROCS --no-videos --resume"
if [ "${PLANNER:-1}" = 1 ]; then
  for t in HLRelocate-v1 HLRelocateObstacles-v1 HLPlaceRoundBowl-v1 HLPlaceRectBowl-v1; do
    python -m policies.evaluate $common --env $t --out runs/eval/table5/visual_planner_s$SEED/$t
  done
  for t in HLRelocate-v1 HLRelocateObstacles-v1 HLPlaceRoundBowl-v1 HLPlaceRectBowl-v1; do
    python -m policies.evaluate $common --env $t --opt ckpt=cvae --out runs/eval/table5/visual_planner_cvae_s$SEED/$t
  done
fi
if [ "${MPC:-1}" = 1 ]; then
  MPC_N=${MPC_N:-9}; MPC_SEED=${MPC_SEED:-$SEED}; COST=${COST:-l1_goal}; MPC_STEPS=${MPC_STEPS:-40}
  cell=runs/eval/table5/perfect_mpc_${COST}_s$MPC_SEED/HLRelocate-v1
  [ "$MPC_STEPS" = 40 ] || cell=runs/eval/table5/perfect_mpc_${COST}_${MPC_STEPS}steps_s$MPC_SEED/HLRelocate-v1
  for i in $(seq 0 $((PROCS - 1))); do
    python -m policies.evaluate --policy perfect_mpc --env HLRelocate-v1 --episodes $MPC_N --seed $MPC_SEED --shard $i/$PROCS \
      --max-low-level-steps $MPC_STEPS --no-videos --resume --threads 1 \
      --opt samples=${MPC_SAMPLES:-40} elites=${MPC_ELITES:-5} execute=${MPC_EXECUTE:-3} cost=$COST \
      --out ${cell}_$i &
  done
  wait
  python -m policies.evaluate_merge --out $cell $(for i in $(seq 0 $((PROCS - 1))); do echo ${cell}_$i; done)
fi
if [ "${VMPC:-1}" = 1 ]; then
  VMPC_N=${VMPC_N:-30}
  python -m hl_tasks.collect_demos --env HLPickPlaceRandom-v1 --policy foresight --T 33 --num-episodes 1000 --seed 0 \
    --num-procs $PROCS --out runs/data/foresight1000 --resume --quiet
  python -m policies.predictive.train --data runs/data/foresight1000 --out runs/train/foresight --init predictive \
    --steps 1000 --eval-every 200 --tail 18 --auto-resume --quiet
  for i in $(seq 0 $((PROCS - 1))); do
    python -m policies.evaluate --policy visual_mpc --env HLRelocate-v1 --episodes $VMPC_N --seed $SEED --shard $i/$PROCS \
      --max-low-level-steps 40 --no-videos --resume --threads 1 \
      --opt ckpt=runs/train/foresight/best.pt retreat=1 samples=${MPC_SAMPLES:-40} elites=${MPC_ELITES:-5} \
      execute=${MPC_EXECUTE:-3} cost=l1_goal \
      --out runs/eval/table5/visual_mpc_foresight_s$SEED/HLRelocate-v1_$i &
  done
  wait
  python -m policies.evaluate_merge --out runs/eval/table5/visual_mpc_foresight_s$SEED/HLRelocate-v1 \
    $(for i in $(seq 0 $((PROCS - 1))); do echo runs/eval/table5/visual_mpc_foresight_s$SEED/HLRelocate-v1_$i; done)
fi
python -m policies.report evaluation runs/eval/table5/*_s$SEED/*/summary.json
