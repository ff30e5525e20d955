#!/usr/bin/env bash
# Study 2 in HLRelocate-v1 from images (the behaviour-cloning issue, part 4): the three read-out probes, then the image
# CNN with the absolute read-out as its bottleneck (hand-relative features computed from the read-out and the robot's
# state), single actions and action chunks with temporal ensembling, each chosen by rollouts on seeds 2000+ and tested
# on 100 test episodes. RUNS="single chunk8" picks the variants; lstm_rl4 and transformer_rl4 are the image-sequence
# models (bc_cnn_lstm, bc_cnn_transformer) on the same read-out, trained from scratch with batches of runs of 4 steps
# that share their frames (--run-length 4, about 3x cheaper); every step resumes. SIDE_BY_SIDE=1 runs the variants of
# RUNS at once, one process (one torch thread) each: two variants on the two cores. PROBE=0 skips the first-frame probe.
set -euo pipefail
RUNS=${RUNS:-"single chunk8"}; SHIFT=${SHIFT:-4}
for r in $RUNS; do
  case $r in single | chunk8 | lstm_rl4 | transformer_rl4) ;;
    *) echo "unknown run '$r' in RUNS (single, chunk8, lstm_rl4, transformer_rl4)" >&2; exit 2 ;;
  esac
done
[ "${PROBE:-1}" = 0 ] || python -m policies.bc.probes first-frame --out runs/probes/first_frame
python -m hl_tasks.collect_demos --env HLRelocate-v1 --num-episodes 600 --num-procs 2 --out runs/demos/relocate600 --resume
python -m policies.bc.convert --src runs/demos/relocate600 --out runs/bc/relocate_images --num-procs 2 --resume
common="--data runs/bc/relocate_images --readout absolute --bottleneck --first-frame --nll-beta 1 \
  --random-shift $SHIFT --select-by rollouts --auto-resume"
# one torch thread a process when the variants share the two cores: two processes of two threads each ran the test
# episodes 4x slower (28 s against 7 s an episode)
threads=2; [ "${SIDE_BY_SIDE:-0}" = 1 ] && threads=1
variant() {
  local r=$1 m extra
  case $r in
    single) m=bc_cnn; extra="" ;;
    chunk8) m=bc_cnn; extra="--chunk 8" ;;
    lstm_rl4) m=bc_cnn_lstm; extra="--run-length 4" ;;
    transformer_rl4) m=bc_cnn_transformer; extra="--run-length 4" ;;
  esac
  python -m policies.bc.train $common --model $m $extra --out runs/bc_train/relocate_cnn_abs_$r
  python -m policies.evaluate --policy $m --env HLRelocate-v1 --episodes 100 --seed 1000 --no-videos --no-strips --threads $threads \
      --opt ckpt=runs/bc_train/relocate_cnn_abs_$r/best.pt --out runs/eval/relocate_image/relocate_cnn_abs_$r --resume
  python -m policies.bc.probes closed-loop --ckpt runs/bc_train/relocate_cnn_abs_$r/best.pt --episodes 20 --seed 2000 \
      --threads $threads --out runs/probes/closed_loop_relocate_cnn_abs_$r
}
for r in $RUNS; do
  if [ "${SIDE_BY_SIDE:-0}" = 1 ]; then variant $r & else variant $r; fi
done
fail=0; for j in $(jobs -p); do wait $j || fail=1; done
[ $fail = 0 ] || { echo "a variant failed (its log above); rerun the same command to resume" >&2; exit 1; }
python -m policies.report bc --eval-root runs/eval/relocate_image runs/bc_train/relocate_cnn_abs_*
