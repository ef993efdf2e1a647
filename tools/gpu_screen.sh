#!/usr/bin/env bash
# Screen a finished tools/gpu_blind_run.sh on the same lent machine: every kept checkpoint on
# stairs 10-17 cm and on flat ground at 0.35 and 0.55 m/s (100 episodes each, one seed), all at once
# on the GPU, packed into one archive ($OUT/screen.tgz: a call brings back only a few files).
#   usage: [FLAT="0.35 0.55"] bash tools/gpu_screen.sh [SEED]
# 0.55 m/s is the speed at which averaged checkpoints are first to lose flat ground. A dozen
# checkpoints take about two minutes with a warm kernel cache, and agree with the same evaluations on
# the CPU within the noise of 100 episodes. Use it to choose which checkpoints to evaluate further on
# the CPU (benchmarks/blind_goal.py) or to average (recipes/average.py) before the machine goes back.
set -u
seed=${1:-0}
out=${OUT:?gpu_screen.sh writes to \$OUT (the output folder of the call)}
run=${RUN_DIR:-/tmp/blind_gpu_run}
ckpts=("$run"/checkpoints/ckpt_*.pt)
[ -f "${ckpts[0]}" ] || { echo "no checkpoints in $run/checkpoints: not the machine the run trained on" >&2; exit 3; }
dir=$(mktemp -d)/screen
mkdir -p "$dir"
# One benchmarks/blind_goal.py per checkpoint (the goal's evaluation settings live there), all at once:
# screen/<frames>/{stairs_seedS,flatV_seedS}.json and goal.json (its verdict over this seed alone).
for c in "${ckpts[@]}"; do
  f=$(basename "$c" .pt); f=${f#ckpt_}
  python benchmarks/blind_goal.py --checkpoint "$c" --dir "$dir/$f" --seeds "$seed" --speeds ${FLAT:-0.35 0.55} \
    --device "${DEVICE:-cuda:0}" --jobs 3 > "$dir/$f.log" 2>&1 && tail -1 "$dir/$f.log" > "$dir/$f/goal.json" &
done
wait
tar czf "$out/screen.tgz" -C "$(dirname "$dir")" screen
echo "screened ${#ckpts[@]} checkpoints (seed $seed): $out/screen.tgz"
