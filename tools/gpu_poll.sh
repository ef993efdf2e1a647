#!/usr/bin/env bash
# One poll of a background tools/gpu_blind_run.sh on a lent machine: wait, then copy to this
# call's $OUT what a machine taken back before the next poll would otherwise lose.
#   usage: bash tools/gpu_poll.sh SECONDS
# - the training logs so far (train.log; with IMITATION=1 also train_flat.log, the flat phase's);
# - checkpoints.tar: every checkpoint the run has kept so far (~1.2 MB each, train.keep_last of them;
#   with IMITATION=1 the flat phase's under flat/), in one archive because a call brings back only a
#   few files. Each one resumes the run (train.resume=ckpt_*.pt train.max_total_minutes=BUDGET) and
#   evaluates as it is (recipes/evaluate.py --checkpoint ckpt_*.pt). Copying the log alone would lose
#   all training done so far when the machine is taken back.
# - warp_cache.tgz (or its .part_NN files): Warp's kernel cache, for the next machine's WARP_CACHE,
#   whenever it has changed since the last poll sent it (new kernels compiled): the run packs it only
#   at its end, so a machine taken back mid-run would otherwise leave none (tools/warp_cache_pack.sh).
# Exits 3 when the run's output folder is not there (a fresh machine: the lent one was given back).
set -u
wait_s=${1:?usage: gpu_poll.sh SECONDS}
out=${OUT:?gpu_poll.sh writes to \$OUT (the output folder of the run call)}
logs=${BLIND_OUT:-/tmp/blind_out}
run=${RUN_DIR:-/tmp/blind_gpu_run}
[ -d "$logs" ] || { echo "no $logs: not the machine the run started on" >&2; exit 3; }
sleep "$wait_s"
for log in train_flat.log train.log; do [ -f "$logs/$log" ] && cp "$logs/$log" "$out/"; done
# a checkpoint is written to a temporary (dot) name and renamed, so the ckpt_*.pt present are whole
kept=$(cd "$run" 2>/dev/null && ls checkpoints/ckpt_*.pt flat/checkpoints/ckpt_*.pt 2>/dev/null)
if [ -n "$kept" ]; then
  tar cf "$out/checkpoints.tar" -C "$run" $kept
  echo "kept: $(echo $kept)"
fi
# the cache's file list as its signature: a new compiled module adds files
sig=$(find ~/.cache/warp -type f ! -name '*.cu' ! -name '*.cpp' 2>/dev/null | sort | md5sum)
if [ -d ~/.cache/warp ] && [ "$sig" != "$(cat "$logs/.warp_cache_sent" 2>/dev/null)" ]; then
  bash "$(dirname "$0")/warp_cache_pack.sh" "$out" && echo "$sig" > "$logs/.warp_cache_sent" \
    && echo "kernel cache: $(cd "$out" && ls warp_cache.tgz* | tr '\n' ' ')"
fi
last=$(ls -t "$logs"/train.log "$logs"/train_flat.log 2>/dev/null | head -1)
[ -n "$last" ] && { grep '^done' "$last" || tail -n 1 "$last"; }
true
