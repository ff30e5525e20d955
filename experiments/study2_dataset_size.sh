#!/usr/bin/env bash
# Study 2, Figure 8: bc_state and bc_transformer trained on the first N training demos (--max-episodes), 100 test
# episodes each; the demos as in study2_table1.sh (405 training demos: N = 1000 means all of them). The committed
# points (docs/results/tables/s2_size.json) were trained at commit 5af99c0 on earlier conversions.
set -euo pipefail
for m in bc_state bc_transformer; do
  for n in 25 100 316 1000; do
    python -m policies.bc.train --model $m --data runs/bc/relocate_state --out runs/bc_size/${m}_$n --max-episodes $n --auto-resume
    python -m policies.evaluate --policy $m --env HLRelocate-v1 --episodes 100 --no-videos --no-strips \
        --opt ckpt=runs/bc_size/${m}_$n/best.pt --out runs/eval/bc_size/${m}_$n --resume
  done
done
python -m policies.report bc --eval-root runs/eval/bc_size runs/bc_size/*
