#!/usr/bin/env bash
# Study 2, Table 1 (state MLP rows): 600 oracle demos of HLRelocate-v1, converted without images, bc_state over
# training seeds with the shared loop, each checkpoint chosen by rollouts on seeds 2000+, then 100 test episodes.
set -euo pipefail
SEEDS=${SEEDS:-"0 1 2"}
python -m hl_tasks.collect_demos --env HLRelocate-v1 --num-episodes 600 --num-procs 2 --out runs/demos/relocate600 --resume
python -m policies.bc.convert --src runs/demos/relocate600 --out runs/bc/relocate_state --no-images --num-procs 2 --resume
for s in $SEEDS; do
  python -m policies.bc.train --model bc_state --data runs/bc/relocate_state --out runs/bc_train/r10_bc_state_s$s --seed $s \
      --select-by rollouts --auto-resume
  python -m policies.evaluate --policy bc_state --env HLRelocate-v1 --episodes 100 --no-videos --no-strips \
      --opt ckpt=runs/bc_train/r10_bc_state_s$s/best.pt --out runs/eval/r10/r10_bc_state_s$s --resume
done
python -m policies.report bc --eval-root runs/eval/r10 runs/bc_train/r10_bc_state_s*
