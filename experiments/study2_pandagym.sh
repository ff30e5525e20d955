#!/usr/bin/env bash
# Study 2 cross-check in panda-gym itself (PandaPickAndPlace-v3, the study's simulator; the [pandagym] extra): the
# reactive expert of HLCubeToGoal-v1 (hl_tasks.panda_gym_setting: panda-gym's 5 cm action scale, its looser grip),
# 3,000 of its demos (seeds 10000-12999; 2,400 train by the index split), then bc_state in Table 1's cube recipe
# (experiments/study2_table1_cube.sh) with beta-NLL and with the study's plain NLL, each chosen by rollouts on seeds
# 2000+ and tested on 200 episodes (seeds 1000-1199). Table 1's panda-gym rows: this, then MODELS=bc_lstm BETAS=1
# and MODELS=bc_transformer BETAS=1 (the expert and the demos are kept and skipped on a rerun). IMAGES=1 collects the
# 96x96 frames too (about 3 s an episode on one core instead of 0.3 s) and adds bc_cnn to MODELS' default.
set -euo pipefail
IMAGES=${IMAGES:-0}; STEPS=${STEPS:-40000}; PROCS=${PROCS:-2}
data=runs/demos/pandagym3000; img="--no-images"
if [ "$IMAGES" = 1 ]; then data=runs/demos/pandagym3000_images; img=""; fi
MODELS=${MODELS:-"bc_state"}; [ "$IMAGES" = 1 ] && MODELS=${MODELS_IMAGES:-"bc_state bc_cnn"}
BETAS=${BETAS:-"1 0"}
python -m policies.evaluate --policy cube_expert --env PandaPickAndPlace-v3 --episodes 200 --seed 1000 --no-videos \
    --no-strips --out runs/eval/pandagym/expert --resume
python -m hl_tasks.collect_demos --env PandaPickAndPlace-v3 --num-episodes 3000 --seed 10000 --num-procs $PROCS $img \
    --out $data --resume --quiet
for m in $MODELS; do
  for b in $BETAS; do
    run=pandagym_${m}_b$b; sel=50; [[ $m == bc_cnn* ]] && sel=30
    python -m policies.bc.train --model $m --data $data --out runs/bc_train/$run --steps $STEPS \
        --head-hidden 64 --toggle-weight 1 --no-residual --encoder conv --nll-beta $b --select-by rollouts \
        --select-episodes $sel --auto-resume
    python -m policies.evaluate --policy $m --env PandaPickAndPlace-v3 --episodes 200 --seed 1000 --no-videos --no-strips \
        --opt ckpt=runs/bc_train/$run/best.pt --out runs/eval/pandagym/$run --resume
  done
done
python -m policies.report evaluation runs/eval/pandagym/*/summary.json
