#!/usr/bin/env bash
# Study 1, Table 7: picking with the Dex-Net-style GQ-CNN on one object (relocate) and several (the bowl scene), on
# the test seeds (the grasp scenes are seeds 0-N of the training tasks). The shipped checkpoint by default; TRAIN=1
# regenerates the grasp data and retrains it first. Two rows: no target mask (the study's protocol) and mask=1 (the
# grasps restricted to the target's mask, built from the current and goal depth images: Dex-Net's own interface).
set -euo pipefail
SEED=${SEED:-1000}; N=${N:-30}; PROCS=${PROCS:-2}
CK=gqcnn
if [ "${TRAIN:-0}" = 1 ]; then
  python -m policies.gqcnn.generate --num-grasps 6000 --out runs/grasps/main --num-procs $PROCS --resume
  python -m policies.gqcnn.train --data runs/grasps/main --out runs/gqcnn/main --auto-resume
  CK=runs/gqcnn/main/best.pt
fi
for t in HLRelocate-v1 HLPlaceRoundBowl-v1; do
  python -m policies.evaluate --policy gqcnn --opt ckpt=$CK --env $t --episodes $N --seed $SEED --max-steps 1 \
      --num-procs $PROCS --no-videos --out runs/eval/table7/gqcnn_s$SEED/$t --resume
  python -m policies.evaluate --policy gqcnn --opt ckpt=$CK mask=1 --env $t --episodes $N --seed $SEED --max-steps 1 \
      --num-procs $PROCS --no-videos --out runs/eval/table7/gqcnn_mask_s$SEED/$t --resume
done
python -m policies.report picks runs/eval/table7/gqcnn_s$SEED/*/summary.json runs/eval/table7/gqcnn_mask_s$SEED/*/summary.json
