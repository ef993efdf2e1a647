#!/usr/bin/env bash
# The blind stage's stairs recipe on one GPU: train with the stairs curriculum, export, keep the
# checkpoints' policies, pack Warp's kernel cache, then evaluate the exported policy on flat ground
# (three commands) and on stairs, 100 episodes each. Meant for a lent machine that may be taken back
# mid-run: start it in the background and poll it (tools/gpu_poll.sh; docs/blind.md#training-on-a-lent-gpu-machine).
#   usage: bash tools/gpu_blind_run.sh MINUTES [extra Hydra overrides...]
#
# Why the settings are what they are (docs/blind.md):
# - performance curriculum with levels from 5 cm: a robot that cannot climb 10 cm gets lower steps;
#   every robot starts at 5 cm (env.curriculum.init_max_level=0) because a spread start raised the
#   levels faster but left the robots climbing far less on low steps. Stairs up and down in equal
#   shares, as the evaluation has them; 10% flat ground.
# - thighs and calves move 0.8 rad per unit action (hips 0.45): at 0.45 a swing foot cannot clear a
#   10-17 cm riser (docs/blind.md#what-an-action-means).
# - 8192 robots, 8 minibatches of 24.6k frames: the step is bound by the host, so twice the robots
#   of 4096 give about 1.3x the frames/s; with them the flat phase is 40 M frames (200 iterations).
# - flat_low_trunk=-200: with 10% flat ground a stairs policy otherwise sags into the flat 0.24 m
#   height rule. forward_overshoot=-60: the released forward term does not punish walking too fast.
# - POLICIES (default 12) checkpoints kept, 40 iterations (~8 M frames) apart, each exported into
#   policies.tar.gz: neighbouring checkpoints differ a lot, so the last need not be the best; screen
#   them (tools/gpu_screen.sh) and choose on one seed, report on others. 12 checkpoints of ~1.2 MB fit
#   the 16 MiB one file of a call may bring back, and span more frames than a 4-minute poll interval.
#
# Environment:
#   OUT (default /tmp/blind_gpu), RUN_DIR (default /tmp/blind_gpu_run): output and run folders.
#   DEVICE (default cuda:0; cpu for a smoke test with small sizes in the overrides).
#   FLAT_FRAMES (default 40000000): the flat phase [frames].
#   WARP_CACHE=FILE.tgz: a ~/.cache/warp packed on an earlier machine of the same GPU architecture (this
#     script's $OUT/warp_cache.tgz, or its .part_NN files), unpacked first so that Warp need not compile
#     its kernels again (a first iteration of about 2 s instead of about 2 minutes). Without one,
#     tools/warp_cuda_cache.py builds an sm_90 cache on a machine without a GPU.
#   IMITATION=1: the released recipe: a flat policy first, then the stairs with the imitation term.
#   ANCHOR=1: one run; when the flat phase ends, the policy of that moment becomes the imitation
#     reference on flat-ground worlds only (0.3 RL + 0.7 MSE there), so the stairs do not wear away
#     the flat gait.
#   EVAL=0: train and export only (evaluate elsewhere, e.g. on the CPU). EVAL_ARGS: extra evaluate.py flags.
# Resume on a later machine: the same overrides plus train.resume=CKPT (last_ckpt.pt, or a checkpoint a
# poll saved) and train.max_total_minutes=BUDGET, MINUTES at least the budget's rest: checkpoints carry
# the run's training time so far (train_seconds), so the segment stops when the segments' sum reaches
# the budget; the final JSON line has this segment's minutes and total_minutes.
# Writes to $OUT: train.log (train_flat.log with IMITATION=1), eval_*.json (flat with training commands,
# flat at 0.35/0.45/0.55 m/s, stairs 10-17 cm and 5-7.5 cm), policy.pt/json, run_logs.tar.gz (the
# CSV/TensorBoard logs as one file), last_ckpt.pt (to resume from), policies.tar.gz, warp_cache.tgz.
# Run it alone on the GPU: two runs split its throughput (tools/gpu_blind_pair.sh).
set -u
minutes=${1:?usage: gpu_blind_run.sh MINUTES [overrides...]}
shift
out=${OUT:-/tmp/blind_gpu}
run=${RUN_DIR:-/tmp/blind_gpu_run}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
if [ -n "${WARP_CACHE:-}" ]; then
  # one file, or the parts a pack over 15 MiB was split into at the end of an earlier run (below)
  if [ -f "$WARP_CACHE" ]; then parts=("$WARP_CACHE"); else parts=("$WARP_CACHE".part_*); fi
  mkdir -p ~/.cache && cat "${parts[@]}" | tar xz -C ~/.cache \
    || { echo "cannot unpack WARP_CACHE=$WARP_CACHE (nor $WARP_CACHE.part_*)" >&2; exit 1; }
fi
device=${DEVICE:-cuda:0}          # DEVICE=cpu for a smoke test with small sizes in the overrides
flat=${FLAT_FRAMES:-40000000}     # the flat phase [frames]
common=(+stage=blind algo=ppo_gpu algo.num_envs=8192 algo.minibatches=8 device="$device" terrain@env.terrain=stairs env.terrain.chamfer=0
  env.curriculum.enabled=true env.curriculum.mode=performance env.curriculum.flat_steps="$flat"
  "+env.curriculum.levels=[0.05,0.075,0.10,0.13,0.16,0.19,0.21,0.23]" +env.curriculum.min_height=0.05
  env.curriculum.init_max_level=0 "env.terrain.mix={flat:0.1,stairs_up:0.45,stairs_down:0.45}"
  +env.reward_scales.forward_overshoot=-60 +env.reward_scales.flat_low_trunk=-200 train.checkpoint_every=40 train.keep_last="${POLICIES:-12}"
  "env.action_scale=[0.45,0.8,0.8]")
if [ "${ANCHOR:-0}" = 1 ]; then
  common+=(algo.imitation.enabled=true algo.imitation.reference=flat_phase "env.imitation_kinds=[flat]")
fi
summary() {  # summary LOG KEY: a field of the training's final JSON line (a list: one item per line)
  tail -1 "$1" | python -c "import json,sys; v=json.loads(sys.stdin.read())['$2']; print(*v if isinstance(v, list) else [v], sep='\\n')"
}
train() {  # train LOG OVERRIDES...: one training run; a failure stops the script (nothing exported, no "done")
  local log=$1; shift
  python recipes/train.py "${common[@]}" "$@" > "$log" 2>&1 || { echo "training failed: see $log" >&2; exit 1; }
}
if [ "${IMITATION:-0}" = 1 ]; then
  # The released recipe: a flat-ground policy first (the flat phase, FLAT_FRAMES), then the stairs
  # with the imitation term pulling rough/up-stairs actions towards that flat policy (0.3 RL + 0.7 MSE).
  # Both phases count against MINUTES.
  train "$out/train_flat.log" train.max_frames="$flat" train.max_minutes="$minutes" hydra.run.dir="$run/flat" "$@"
  flat_min=$(summary "$out/train_flat.log" minutes)
  ref=$(summary "$out/train_flat.log" checkpoint)
  left=$(python -c "print(max(0.5, $minutes - $flat_min))")
  train "$out/train.log" train.resume="$ref" algo.imitation.enabled=true algo.imitation.reference="$ref" \
    train.max_minutes="$left" hydra.run.dir="$run" "$@"
else
  train "$out/train.log" train.max_minutes="$minutes" hydra.run.dir="$run" "$@"
fi
policy=$run/export/policy.pt
cp "$policy" "$run/export/policy.json" "$out/"
tar czf "$out/run_logs.tar.gz" -C "$run" logs
# The last full checkpoint (optimiser, normalisation, per-world curriculum levels; ~1-2 MB), so that a
# later machine can resume the run (train.resume=...) for the rest of the 20-minute budget. Named by the
# run's own summary: a reused RUN_DIR may hold an earlier run's checkpoints with more frames.
cp "$(summary "$out/train.log" checkpoint)" "$out/last_ckpt.pt"
# the kept checkpoints' policies, to choose from (one process: Python's start-up costs device time);
# only this run's, as its summary lists them: a reused RUN_DIR keeps an earlier run's beside them
mapfile -t kept < <(summary "$out/train.log" checkpoints)
rm -rf "$run/policies"
python recipes/export.py --checkpoint "${kept[@]}" --output "$run/policies/" --force > /dev/null
tar czf "$out/policies.tar.gz" -C "$run" policies
# Warp's kernel cache as this run left it, for the next machine's WARP_CACHE: code changes that touch
# kernels (a new njmax, say) compile a few modules again, and this keeps them (split into parts when
# over 15 MiB: tools/warp_cache_pack.sh). gpu_poll.sh sends one early, as the run goes.
bash "$(dirname "$0")/warp_cache_pack.sh" "$out" || true
if [ "${EVAL:-1}" = 0 ]; then   # EVAL=0: evaluate elsewhere (the device time is spent on training)
  echo "done: $out (no evaluations)" >> "$out/train.log"
  exit 0
fi
# The evaluations at once (each is a separate process; on a GPU they overlap well).
ev=(python recipes/evaluate.py --checkpoint "$policy" --episodes 100 --num-envs 100 --device "$device" ${EVAL_ARGS:-})
"${ev[@]}" --output "$out/eval_flat_sampled.json" > "$out/eval_flat_sampled.log" 2>&1 &   # commands drawn as in training
for vx in 0.35 0.45 0.55; do
  "${ev[@]}" --command "$vx" 0 --output "$out/eval_flat_cmd$vx.json" > "$out/eval_flat_cmd$vx.log" 2>&1 &
done
"${ev[@]}" --terrain stairs --kinds stairs_up stairs_down --stair-height 0.10 0.17 \
  --output "$out/eval_stairs.json" > "$out/eval_stairs.log" 2>&1 &
"${ev[@]}" --terrain stairs --kinds stairs_up stairs_down --stair-height 0.05 0.075 \
  --output "$out/eval_stairs_low.json" > "$out/eval_stairs_low.log" 2>&1 &   # 5-7.5 cm: does it climb at all?
wait
echo "done: $out" >> "$out/train.log"
