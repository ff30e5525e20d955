#!/usr/bin/env bash
# Study 1, Table 7: picking with the Dex-Net-style GQ-CNN on one object (relocate) and several (the bowl scene).
set -euo pipefail
SEED=${SEED:-1000}; N=${N:-20}
python -m policies.gqcnn.generate --num-grasps 6000 --out runs/grasps/main --num-procs 2 --resume
python -m policies.gqcnn.train --data runs/grasps/main --out runs/gqcnn/main --auto-resume
for t in HLRelocate-v1 HLPlaceRoundBowl-v1; do
  python -m policies.evaluate --policy gqcnn --env $t --episodes $N --seed $SEED --max-steps 1 \
      --opt ckpt=runs/gqcnn/main/best.pt --out runs/eval/table7/gqcnn_s$SEED/$t --resume
done
python -m policies.report picks runs/eval/table7/*/*/summary.json
