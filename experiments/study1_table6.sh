#!/usr/bin/env bash
# Study 1, Table 6: Transporter (plain, goal-conditioned) trained on 500 round-bowl demos, then the round and the
# unseen rectangle bowl. SEED=0 reproduces the committed rows (the demos' own scenes: --allow-train-seeds);
# SEED=1000 measures on the test seeds. The visual planner's columns come from study1_table5.sh.
set -euo pipefail
SEED=${SEED:-0}; N=${N:-20}
ALLOW=""; [ "$SEED" -lt 500 ] && ALLOW="--allow-train-seeds"
python -m hl_tasks.collect_demos --env HLPlaceRoundBowl-v1 --num-episodes 500 --num-procs 2 --out runs/demos/round500 --resume
python -m transporter_baseline.train --data runs/demos/round500 --out runs/transporter/plain500 --auto-resume
python -m transporter_baseline.train --data runs/demos/round500 --out runs/transporter/goal500 --goal --auto-resume
for t in HLPlaceRoundBowl-v1 HLPlaceRectBowl-v1; do
  python -m policies.evaluate --policy transporter --env $t --episodes $N --seed $SEED --max-steps 3 $ALLOW \
      --opt ckpt=runs/transporter/plain500/best.pt --out runs/eval/table6/transporter_s$SEED/$t --resume
  python -m policies.evaluate --policy transporter_goal --env $t --episodes $N --seed $SEED --max-steps 3 $ALLOW \
      --opt ckpt=runs/transporter/goal500/best.pt --out runs/eval/table6/transporter_goal_s$SEED/$t --resume
done
python -m policies.report evaluation runs/eval/table6/*/*/summary.json
