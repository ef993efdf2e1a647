#!/usr/bin/env bash
# Screen a finished benchmarks/gpu_blind_run.sh on the same lent machine: every kept checkpoint on
# stairs 10-17 cm and on flat ground at 0.35 and 0.55 m/s (100 episodes each, one seed), all at once
# on the GPU, packed into one archive ($OUT/screen.tgz: a call brings back only a few files).
#   usage: [FLAT="0.35 0.55"] bash benchmarks/gpu_screen.sh [SEED]
# 0.55 m/s is where averaged checkpoints lost flat ground on December 15 2026 (docs/blind_runs.md).
# On December 15 2026 (one H100, warm kernel cache) the 24 evaluations of 12 checkpoints (stairs and
# flat 0.35) took 125 s; on an H200 the 24 of 8 checkpoints (FLAT="0.35 0.55") 112 s. Both agreed
# with the same evaluations on the CPU within the 100 episodes' noise (stairs 72/72, 74/76, 61/60%
# on the CPU/GPU for three checkpoints of the first, 76/74, 75/76% for two of the second; flat
# ground within a point or two; docs/blind_runs.md). Use it to choose which
# checkpoints to average (recipes/average.py) and evaluate further on the CPU.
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
