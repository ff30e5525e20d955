#!/usr/bin/env bash
# Study 2, Table 1 (state rows) in HLRelocate-v1: 600 oracle demos, converted without images, each state model over
# training seeds with the shared loop, each checkpoint chosen by rollouts on seeds 2000+, then 100 test episodes.
# MODELS picks the models (bc_state, bc_lstm, bc_transformer), NLL_BETA the loss (0: the study's plain Gaussian NLL;
# 1: beta-NLL, the cube table's loss), OBS_STEPS the states bc_state sees side by side (1: the study's; 2: Diffusion
# Policy's n_obs_steps, the object's motion since the last step), RECIPE=rm_mg robomimic's low-dim recipe for
# machine-generated data (1024 x 1024, batch 100, 200,000 steps at lr 1e-3, no GMM; ~1.5 h a seed quiet); every step
# resumes. RECIPE=rm_mg NLL_BETA=1 SEEDS=1 is the r12 row (its run is named r12_bc_state_rm_mg_s1). RUN_LENGTH=K
# draws the sequence models' batches as runs of K consecutive steps (--run-length; 1: independent windows).
set -euo pipefail
SEEDS=${SEEDS:-"0 1 2"}; MODELS=${MODELS:-bc_state}; NLL_BETA=${NLL_BETA:-0}; OBS_STEPS=${OBS_STEPS:-1}; RECIPE=${RECIPE:-shared}
RUN_LENGTH=${RUN_LENGTH:-1}
tag=""; [ "$NLL_BETA" != 0 ] && tag="_beta$NLL_BETA"; [ "$OBS_STEPS" != 1 ] && tag="${tag}_obs$OBS_STEPS"
[ "$RUN_LENGTH" != 1 ] && tag="${tag}_rl$RUN_LENGTH"
round=r10; extra=""
case "$RECIPE" in
  shared) ;;
  rm_mg)
    [ "$NLL_BETA" = 1 ] || { echo "RECIPE=rm_mg is run with beta-NLL: set NLL_BETA=1 (got $NLL_BETA)" >&2; exit 2; }
    round=r12; tag="_rm_mg${tag#_beta1}"
    extra="--head-hidden 1024 --latent 1024 --batch-size 100 --lr 1e-3 --steps 200000 --eval-every 25000" ;;
  *) echo "unknown RECIPE=$RECIPE (shared or rm_mg)" >&2; exit 2 ;;
esac
python -m hl_tasks.collect_demos --env HLRelocate-v1 --num-episodes 600 --num-procs 2 --out runs/demos/relocate600 --resume
python -m policies.bc.convert --src runs/demos/relocate600 --out runs/bc/relocate_state --no-images --num-procs 2 --resume
for m in $MODELS; do
  for s in $SEEDS; do
    run=${round}_$m${tag}_s$s
    python -m policies.bc.train --model "$m" --data runs/bc/relocate_state --out "runs/bc_train/$run" --seed "$s" \
        --nll-beta "$NLL_BETA" --obs-steps "$OBS_STEPS" --run-length "$RUN_LENGTH" $extra --select-by rollouts --auto-resume
    python -m policies.evaluate --policy "$m" --env HLRelocate-v1 --episodes 100 --no-videos --no-strips \
        --opt "ckpt=runs/bc_train/$run/best.pt" --out "runs/eval/$round/$run" --resume
  done
done
python -m policies.report bc --eval-root runs/eval/$round runs/bc_train/${round}_*
