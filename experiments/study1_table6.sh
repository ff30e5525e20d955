#!/usr/bin/env bash
# Study 1, Table 6: Transporter (plain, goal-conditioned) trained on 500 round-bowl demos (seeds 0-499), then the
# round bowl, the unseen rectangle bowl (orange) and the same tray in the round bowl's blue (shape only changes), on
# the test seeds 1000+, and the visual planner (the shipped predictor, Table 5's settings: its defaults) on the same
# seeds. The shipped checkpoints by default; TRAIN=1 retrains the Transporters first.
set -euo pipefail
SEED=${SEED:-1000}; N=${N:-30}; PROCS=${PROCS:-2}
PLAIN=transporter; GOAL=transporter_goal
if [ "${TRAIN:-0}" = 1 ]; then
  python -m hl_tasks.collect_demos --env HLPlaceRoundBowl-v1 --num-episodes 500 --num-procs $PROCS --out runs/demos/round500 --resume
  python -m transporter_baseline.train --data runs/demos/round500 --out runs/transporter/plain500 --auto-resume
  python -m transporter_baseline.train --data runs/demos/round500 --out runs/transporter/goal500 --goal --auto-resume
  PLAIN=runs/transporter/plain500/best.pt; GOAL=runs/transporter/goal500/best.pt
fi
for pol in transporter transporter_goal; do
  CK=$PLAIN; [ $pol = transporter_goal ] && CK=$GOAL
  common="--policy $pol --opt ckpt=$CK --episodes $N --seed $SEED --max-steps 3 --num-procs $PROCS --no-videos --resume"
  python -m policies.evaluate $common --env HLPlaceRoundBowl-v1 --out runs/eval/table6/${pol}_s$SEED/round
  python -m policies.evaluate $common --env HLPlaceRectBowl-v1 --out runs/eval/table6/${pol}_s$SEED/rect
  python -m policies.evaluate $common --env HLPlaceRectBowl-v1 --env-kwarg tray_color=blue --out runs/eval/table6/${pol}_s$SEED/rect_blue
done
common="--policy visual_planner --episodes $N --seed $SEED --max-steps 3 --num-procs $PROCS --no-videos --resume"
python -m policies.evaluate $common --env HLPlaceRoundBowl-v1 --out runs/eval/table6/visual_planner_s$SEED/round
python -m policies.evaluate $common --env HLPlaceRectBowl-v1 --out runs/eval/table6/visual_planner_s$SEED/rect
python -m policies.evaluate $common --env HLPlaceRectBowl-v1 --env-kwarg tray_color=blue --out runs/eval/table6/visual_planner_s$SEED/rect_blue
python -m policies.report evaluation runs/eval/table6/*_s$SEED/*/summary.json
