#!/usr/bin/env bash
# Study 2, Table 1 in the study's own setting (HLCubeToGoal-v1): 3,000 expert demos (seeds 10000-12999; 2,400 train
# by the index split), the six models in the study's form (head 64/32, plain NLL, uniform rows, no residual, the
# plain CNN on the 96x96 RGB frame alone) with the shared schedule and EMA, each checkpoint chosen by rollouts on
# seeds 2000+, then 200 test episodes (seeds 1000-1199). MODELS= picks a subset; SIDE_BY_SIDE=1 trains and tests
# them at once, one process (one torch thread) each: two models on the two cores.
set -euo pipefail
MODELS=${MODELS:-"bc_state bc_lstm bc_transformer bc_cnn bc_cnn_lstm bc_cnn_transformer"}
STEPS=${STEPS:-40000}
SELECT_EPISODES=${SELECT_EPISODES:-50}   # rollouts per snapshot for the checkpoint choice (image models: 30, ~4 s each)
NLL_BETA=${NLL_BETA:-0}   # 0: the study's plain Gaussian NLL; 1: beta-NLL (docs/notebook/bc.md: 4% against 92% on a probe)
SHIFT=${SHIFT:-0}   # image models: random-shift augmentation of up to SHIFT pixels (the anchors' random crop); 0: off
PROPRIO=${PROPRIO:-auto}   # image models: on = the robot's own state beside the frame (the anchors' form); auto: the frame alone
RUN_LENGTH=${RUN_LENGTH:-1}   # sequence models: batches of runs of K consecutive steps sharing their frames (--run-length); 1: independent windows
RESIDUAL=${RESIDUAL:-off}   # sequence models: on = the current step's feature also goes straight to the head (--residual, the HLRelocate form); off: the study's
case $RESIDUAL in on|off) ;; *) echo "error: RESIDUAL must be on or off, got '$RESIDUAL'" >&2; exit 2 ;; esac
WINDOW=${WINDOW:-5}   # sequence models: steps seen, the current one included (--window); 5: the study's, 2: Diffusion Policy's
LSTM_HIDDEN=${LSTM_HIDDEN:-32}   # CNN+LSTM / LSTM: the width of its two layers (--lstm-hidden); 32: the study's, 1000: robomimic's image BC-RNN
ENCODER=${ENCODER:-conv}   # image models: conv = the study's plain CNN; keypoints = a spatial soft-argmax read-out (robomimic's SpatialSoftmax; not the study's form)
case $ENCODER in conv|keypoints) ;; *) echo "error: ENCODER must be conv or keypoints, got '$ENCODER'" >&2; exit 2 ;; esac
CHUNK=${CHUNK:-1}   # actions predicted a step, executed as their temporal ensemble (--chunk; ACT / Diffusion Policy); 1: the study's single action
[[ $CHUNK =~ ^[0-9]+$ && $CHUNK -ge 1 ]] || { echo "error: CHUNK must be a whole number of actions >= 1, got '$CHUNK'" >&2; exit 2; }
SEED=${SEED:-0}   # the training seed (--seed); run names gain _s$SEED when it is not 0
[[ $SEED =~ ^[0-9]+$ ]] || { echo "error: SEED must be a whole number, got '$SEED'" >&2; exit 2; }
[[ $WINDOW =~ ^[0-9]+$ && $WINDOW -ge 2 ]] || { echo "error: WINDOW must be a whole number of steps >= 2, got '$WINDOW'" >&2; exit 2; }
[[ $LSTM_HIDDEN =~ ^[0-9]+$ && $LSTM_HIDDEN -ge 1 ]] || { echo "error: LSTM_HIDDEN must be a positive width, got '$LSTM_HIDDEN'" >&2; exit 2; }
[ "${SKIP_COLLECT:-0}" = 1 ] || python -m hl_tasks.collect_demos --env HLCubeToGoal-v1 --num-episodes 3000 --seed 10000 --num-procs 2 \
    --out runs/demos/cube3000 --resume
[ "${SKIP_COLLECT:-0}" = 1 ] || python -m policies.evaluate --policy cube_expert --env HLCubeToGoal-v1 --episodes 200 --seed 1000 \
    --out runs/eval/cube/expert --resume
threads=2; [ "${SIDE_BY_SIDE:-0}" = 1 ] && threads=1  # one torch thread a process when two models share the cores
model() {
  local m=$1 run aug res=--no-residual seq=0
  [[ $m == *_lstm || $m == *_transformer ]] && seq=1
  run=cube_${m}_b$NLL_BETA; aug=""
  if [ "$SHIFT" != 0 ] && [[ $m == bc_cnn* ]]; then run=${run}_shift$SHIFT; aug="--random-shift $SHIFT"; fi
  if [ "$ENCODER" = keypoints ] && [[ $m == bc_cnn* ]]; then run=${run}_kp; fi
  if [ "$PROPRIO" = on ] && [[ $m == bc_cnn* ]]; then run=${run}_proprio; aug="$aug --proprio on"; fi
  if [ "$RUN_LENGTH" != 1 ] && [ $seq = 1 ]; then run=${run}_rl$RUN_LENGTH; aug="$aug --run-length $RUN_LENGTH"; fi
  if [ "$RESIDUAL" = on ] && [ $seq = 1 ]; then run=${run}_res; res=--residual; fi
  if [ "$WINDOW" != 5 ] && [ $seq = 1 ]; then run=${run}_w$WINDOW; aug="$aug --window $WINDOW"; fi
  if [ "$LSTM_HIDDEN" != 32 ] && [[ $m == *_lstm ]]; then run=${run}_h$LSTM_HIDDEN; aug="$aug --lstm-hidden $LSTM_HIDDEN"; fi
  if [ "$CHUNK" != 1 ]; then run=${run}_chunk$CHUNK; aug="$aug --chunk $CHUNK"; fi
  if [ "$SEED" != 0 ]; then run=${run}_s$SEED; fi
  local enc=conv; [[ $m == bc_cnn* ]] && enc=$ENCODER
  python -m policies.bc.train --model $m --data runs/demos/cube3000 --out runs/bc_train/$run --steps $STEPS \
      --head-hidden 64 --toggle-weight 1 $res --encoder $enc --nll-beta $NLL_BETA $aug --select-by rollouts \
      --select-episodes $SELECT_EPISODES --seed $SEED --auto-resume
  python -m policies.evaluate --policy $m --env HLCubeToGoal-v1 --episodes 200 --seed 1000 --no-videos --no-strips \
      --threads $threads --opt ckpt=runs/bc_train/$run/best.pt --out runs/eval/cube/$run --resume
}
for m in $MODELS; do
  if [ "${SIDE_BY_SIDE:-0}" = 1 ]; then model $m & else model $m; fi
done
fail=0; for j in $(jobs -p); do wait $j || fail=1; done
[ $fail = 0 ] || { echo "a model failed (its log above); rerun the same command to resume" >&2; exit 1; }
python -m policies.report bc --eval-root runs/eval/cube runs/bc_train/cube_*
