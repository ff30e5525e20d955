#!/usr/bin/env bash
# Study 2, Figure 8 in the study's own setting (HLCubeToGoal-v1): bc_state (beta-NLL, the recipe of
# study2_table1_cube.sh) trained on the first N training demos (N = 24, 75, 240, 750, 2400) of runs/demos/cube3000 (--max-episodes N; N = 2400 is
# the whole training split), checkpoints chosen by rollouts on seeds 2000+, 200 test episodes each (seeds 1000-1199).
# MODELS= and SIZES= pick a subset.
set -euo pipefail
MODELS=${MODELS:-"bc_state"}
SIZES=${SIZES:-"24 75 240 750 2400"}
python -m hl_tasks.collect_demos --env HLCubeToGoal-v1 --num-episodes 3000 --seed 10000 --num-procs 2 \
    --out runs/demos/cube3000 --resume
for m in $MODELS; do
  for n in $SIZES; do
    python -m policies.bc.train --model $m --data runs/demos/cube3000 --out runs/bc_size/cube_${m}_b1_$n --max-episodes $n \
        --head-hidden 64 --toggle-weight 1 --no-residual --encoder conv --nll-beta 1 --select-by rollouts --auto-resume
    python -m policies.evaluate --policy $m --env HLCubeToGoal-v1 --episodes 200 --seed 1000 --no-videos --no-strips \
        --opt ckpt=runs/bc_size/cube_${m}_b1_$n/best.pt --out runs/eval/cube_size/cube_${m}_b1_$n --resume
  done
done
python -m policies.report bc --eval-root runs/eval/cube_size runs/bc_size/cube_*
