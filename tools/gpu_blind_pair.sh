#!/usr/bin/env bash
# Two blind GPU runs side by side on one GPU (an A/B comparison on one machine): the plain curriculum
# and the released recipe with the imitation term (IMITATION=1), each in its own run and output
# folder: ${OUT_ROOT:-/tmp/blind_pair}/{plain,imitation}. Each run gets MINUTES of training. The two
# split the GPU's throughput rather than add to it: for a timed result run one (tools/gpu_blind_run.sh).
#   usage: bash tools/gpu_blind_pair.sh MINUTES [extra Hydra overrides for both...]
set -u
minutes=${1:?usage: gpu_blind_pair.sh MINUTES [overrides...]}
shift
root=${OUT_ROOT:-/tmp/blind_pair}
here=$(dirname "$0")
OUT=$root/plain RUN_DIR=$root/run_plain bash "$here/gpu_blind_run.sh" "$minutes" "$@" &
IMITATION=1 OUT=$root/imitation RUN_DIR=$root/run_imitation bash "$here/gpu_blind_run.sh" "$minutes" "$@" &
wait
echo done > "$root/done"
