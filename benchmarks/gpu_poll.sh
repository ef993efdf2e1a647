#!/usr/bin/env bash
# One poll of a background benchmarks/gpu_blind_run.sh on a lent machine: wait, then copy to this
# call's $OUT what a machine taken back before the next poll would otherwise lose.
#   usage: bash benchmarks/gpu_poll.sh SECONDS
# - train.log (the progress lines so far);
# - checkpoints.tar: every checkpoint the run has kept so far (~1.2 MB each, train.keep_last of them),
#   in one archive because a call brings back at most 8 files. Each one resumes the run
#   (train.resume=ckpt_*.pt) and evaluates as it is (recipes/evaluate.py --checkpoint ckpt_*.pt).
# On December 14 2026 an H100 was taken back 4.7 minutes before the end of a 15-minute run whose
# polls had copied train.log only: its 150 M frames of training were lost with it.
# Exits 3 when the run's log is not there (a fresh machine: the lent one was given back).
set -u
wait_s=${1:?usage: gpu_poll.sh SECONDS}
out=${OUT:?gpu_poll.sh writes to \$OUT (the output folder of the run call)}
log=${BLIND_OUT:-/tmp/blind_out}/train.log
ckpts=${RUN_DIR:-/tmp/blind_gpu_run}/checkpoints
[ -f "$log" ] || { echo "no $log: not the machine the run started on" >&2; exit 3; }
sleep "$wait_s"
cp "$log" "$out/"
# a checkpoint is written to a temporary name and renamed, so the *.pt present are whole files
if compgen -G "$ckpts/*.pt" > /dev/null; then
  tar cf "$out/checkpoints.tar" -C "$ckpts" $(cd "$ckpts" && ls ckpt_*.pt)
  echo "kept: $(cd "$ckpts" && ls ckpt_*.pt | tr '\n' ' ')"
fi
grep '^done' "$log" || tail -n 1 "$log"
