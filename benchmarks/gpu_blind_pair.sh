#!/usr/bin/env bash
# Two blind GPU runs side by side on one GPU (an A/B comparison in one lease): the plain curriculum
# and the released recipe with the imitation term (IMITATION=1), each in its own run and output
# folder: ${OUT_ROOT:-/tmp/blind_pair}/{plain,imitation}. Each run gets MINUTES of training.
#   usage: bash benchmarks/gpu_blind_pair.sh MINUTES [extra Hydra overrides for both...]
set -u
minutes=${1:?usage: gpu_blind_pair.sh MINUTES [overrides...]}
shift
root=${OUT_ROOT:-/tmp/blind_pair}
here=$(dirname "$0")
OUT=$root/plain RUN_DIR=$root/run_plain bash "$here/gpu_blind_run.sh" "$minutes" "$@" &
IMITATION=1 OUT=$root/imitation RUN_DIR=$root/run_imitation bash "$here/gpu_blind_run.sh" "$minutes" "$@" &
wait
echo done > "$root/done"
