#!/usr/bin/env bash
# The blind stage's GPU result in one go: train with the stairs curriculum (performance mode, with
# levels from 5 cm: a robot that cannot climb 10 cm gets lower steps), then evaluate the exported
# policy on flat ground (three commands) and on 10-17 cm stairs, 100 episodes each.
#   usage: bash benchmarks/gpu_blind_run.sh MINUTES [extra Hydra overrides...]
# Every robot starts the stairs at 5 cm: a start spread up to 16 cm (env.curriculum.init_max_level=4)
# raised the levels faster, but its robots climbed far less on 5-7.5 cm steps (+0.02 m, in the
# 13-minute H100 run of December 2026 and in a CPU check, against +0.07 to +0.11 m from a 5 cm start
# on the CPU; docs/blind_runs.md). Stairs up and down in equal shares (the evaluation's).
# Thighs and calves move 0.8 rad per unit action (hips 0.45): at 0.45 a swing foot cannot clear a
# 10-17 cm riser (docs/blind.md#what-an-action-means).
# 8192 robots (8 minibatches of 24.6k frames): the step is bound by the host, so twice the robots of
# 4096 gave ~1.3x the frames/s on an H100 (190-225k); with them the flat phase is 40 M frames (200
# iterations, as 20 M at 4096). The December 13 2026 night run: `bash benchmarks/gpu_blind_run.sh 14`.
# The December 14 2026 H100 run (the same command, 14 minutes): its last policy flat 100/100/100%,
# stairs 10-17 cm 56%; its 145 M-frame checkpoint (13.8 minutes in) flat 100/100/99-100%, stairs
# 62-69% over three evaluation seeds (docs/blind_runs.md). Hence POLICIES below.
# Until then "env.terrain.mix={flat:0.2,...}" trained with 10% flat all the same (the curriculum
# took its flat share from curriculum.flat_fraction alone); it now keeps the mix's share.
# The heading hold's limit at 0.4 rad/s in training and evaluation (the December 14 2026 morning run,
# 11 minutes, "+env.commands.stairs_wz=[-0.4,0.4]"): flat 100%, stairs 10-17 cm at most 56%; the yaw
# rule still ended 18-50% of the up-stairs episodes (docs/blind_runs.md).
# flat_low_trunk=-200 (the trunk's shortfall below 0.27 m on flat-ground worlds): with 10% flat
# ground the stairs policies sagged into the flat 0.24 m height rule (flat 66-81%); the December 15
# 2026 run with it (19.5 minutes, one H100): its 228.1 M checkpoint flat 98/100/99% (stairs 49-67%),
# the mean of three kept checkpoints (recipes/average.py) stairs 10-17 cm 67-77% over five seeds
# (flat 98/93/89%): docs/blind_runs.md. Screen the kept checkpoints before giving the machine back:
# benchmarks/gpu_screen.sh.
# The GPU goal was met (December 15 2026) by that run's 204.5 M checkpoint (15.7 minutes) resumed on
# an H200 with the term three times as strong, for the 4.2 minutes left:
#   bash benchmarks/gpu_blind_run.sh 6 train.resume=ckpt_000204472320.pt train.max_total_minutes=19.9 \
#     ++env.reward_scales.flat_low_trunk=-600
# its 220.2 M checkpoint (16.8 minutes in all): flat 97-100% at 0.35/0.45/0.55 m/s and stairs 10-17 cm
# 72-77% over five seeds (benchmarks/blind_goal.py); its later checkpoints sagged on flat ground again.
# With WARP_CACHE the first iteration took 2 s (115 s without): 18 minutes of training fit the 20.
# Run it alone on the GPU (two runs split its throughput: benchmarks/gpu_blind_pair.sh, docs/blind.md).
# IMITATION=1: the released recipe, a flat policy first, then the stairs with the imitation term.
# ANCHOR=1: one run; when the flat phase ends, the policy of that moment becomes the imitation
# reference on flat-ground worlds only (0.3 RL + 0.7 MSE there), so that the stairs do not wear away
# the flat gait (in the December 14 2026 H200 run the policy walked flat ground at 0.35-0.55 m/s in
# 100% of episodes after 77 M frames, 40 M of them flat; the 152 M-frame policy in 93%/81% at 0.45/0.55).
# Resume on a later machine: the same overrides plus train.resume=last_ckpt.pt (or a checkpoint that
# a poll saved: benchmarks/gpu_poll.sh) and train.max_total_minutes=20, MINUTES at least the budget's
# rest: the checkpoints carry the run's training time so far (train_seconds), so the segment stops when
# the segments' sum reaches 20 minutes; the final JSON line has this segment's minutes and total_minutes.
# EVAL=0: train and export only (evaluate the policy elsewhere, e.g. on the CPU).
# POLICIES (default 12): the run keeps that many checkpoints, 40 iterations (~8 M frames) apart, and
# policies.tar.gz holds each one's exported policy (0.3 MB each), to choose from by evaluation:
# the last policy need not be the best (choose on one evaluation seed, report others). gpu_poll.sh
# brings the kept checkpoints back (1.2 MB each: 12 fit the 16 MiB of one file). At 321k frames/s (an
# H100, December 15 2026) a four-minute poll interval is ~77 M frames: 8 kept (63 M) let two
# checkpoints rotate out between polls unseen; 12 span 94 M.
# WARP_CACHE=FILE.tgz: a ~/.cache/warp packed on an earlier machine of the same GPU architecture (the
# $OUT/warp_cache.tgz, or its .part_NN files, that each run of this script packs at its end, below); unpacked first, so Warp
# need not compile its kernels again (the December 14 2026 morning run: first iteration 2 s instead of 115 s).
# Without one, benchmarks/warp_cuda_cache.py builds an sm_90 cache on a CPU-only machine (docs/blind.md):
# on an H100, December 14 2026, its first iteration took 19 s instead of 115 s.
# Writes to ${OUT:-/tmp/blind_gpu}: train.log (train_flat.log with IMITATION=1), eval_*.json (flat with training commands, flat at
# 0.35/0.45/0.55 m/s, stairs 10-17 cm and 5-7.5 cm), policy.pt/json and run_logs.tar.gz
# (the CSV/TensorBoard logs, packed so that they travel as one file), last_ckpt.pt (to resume from). Run it in the background
# on a lent machine (setsid nohup ... &) and poll train.log, copying what is there to the call's
# $OUT at every poll (a lent machine can be taken back at any time): see docs/blind.md.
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
# over 15 MiB: benchmarks/warp_cache_pack.sh). gpu_poll.sh sends one early, as the run goes.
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
