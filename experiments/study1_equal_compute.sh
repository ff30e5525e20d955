#!/usr/bin/env bash
# Study 1, Tables 1-3 at equal compute (the fair-tables issue): the predictor (svg) and the CVAE trained from scratch
# with the shared loop on the same data (random1000: HLPickPlaceRandom-v1 seeds 0-999), the same augmentation
# (left-right flips, the one both can take) and the same number of examples (STEPS x BATCH episodes), SEEDS training
# seeds each; BABBLING=1 adds the predictor's recipe on 1,000 babbling episodes (Table 2's low-level data) at the same
# budget. Each model is then scored on the 100 test pick-and-places of experiments/study1_prediction.sh (seeds
# 6000-6099), and `python -m policies.report prediction` prints Tables 1-3 of them. Runs go two at a time, one
# thread each; every step resumes (--auto-resume), so an interrupted run continues where it stopped.
set -euo pipefail
STEPS=${STEPS:-2500}; BATCH=${BATCH:-16}; SEEDS=${SEEDS:-"0 1"}; PROCS=${PROCS:-2}; BABBLING=${BABBLING:-0}
collect="python -m hl_tasks.collect_demos --env HLPickPlaceRandom-v1 --num-procs $PROCS --resume --quiet"
$collect --policy random --num-episodes 1000 --out runs/data/random1000
$collect --policy random --num-episodes 100 --seed 6000 --out runs/data/random_test100
data_of() { [ "$1" = babbling ] && echo runs/data/babbling1000 || echo runs/data/random1000; }
runs=""
for m in svg cvae; do for s in $SEEDS; do runs="$runs ${m}_s$s"; done; done
if [ "$BABBLING" = 1 ]; then
  $collect --policy babbling --num-episodes 1000 --seed 3000 --out runs/data/babbling1000
  for s in $SEEDS; do runs="$runs babbling_s$s"; done
fi
train() {  # NAME = MODEL_sSEED
  local name=$1 m=${1%_s*} s=${1##*_s} model=svg
  [ "$m" = cvae ] && model=cvae
  python -m policies.predictive.train --data "$(data_of "$m")" --out "runs/train/eq_$name" --model $model --flips lr \
      --steps "$STEPS" --batch-size "$BATCH" --seed "$s" --auto-resume --quiet
}
set -- $runs
while [ $# -gt 0 ]; do  # two runs side by side
  train "$1" &
  [ $# -gt 1 ] && train "$2" &
  wait
  shift $(( $# > 1 ? 2 : 1 ))
done
for name in $runs; do
  python -m policies.eval_prediction --ckpt "runs/train/eq_$name/best.pt" --data runs/data/random_test100 --split all \
      --out "runs/eval/pred/eq_$name.json"
done
python -m policies.report prediction $(for name in $runs; do echo runs/eval/pred/eq_$name.json; done)
