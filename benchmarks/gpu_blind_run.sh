#!/usr/bin/env bash
# The blind stage's GPU result in one go: train with the stairs curriculum (performance mode, with
# levels from 5 cm: a robot that cannot climb 10 cm gets lower steps), then evaluate the exported
# policy on flat ground (three commands) and on 10-17 cm stairs, 100 episodes each.
#   usage: bash benchmarks/gpu_blind_run.sh MINUTES [extra Hydra overrides...]
# Every robot starts the stairs at 5 cm: a start spread up to 16 cm (env.curriculum.init_max_level=4)
# raised the levels faster, but its robots climbed far less on 5-7.5 cm steps (+0.02 m, in the
# 13-minute H100 run of December 2026 and in a CPU check, against +0.07 to +0.11 m from a 5 cm start
# on the CPU; docs/blind.md#stairs). Stairs up and down in equal shares (the evaluation's).
# Writes to ${OUT:-/tmp/blind_gpu}: train.log, eval_*.json (flat with training commands, flat at
# 0.35/0.45/0.55 m/s, stairs 10-17 cm and 5-7.5 cm), policy.pt/json and run_logs.tar.gz
# (the CSV/TensorBoard logs, packed so that they travel as one file). Run it in the background
# on a lent machine (setsid nohup ... &) and poll train.log, copying what is there to the call's
# $OUT at every poll (a lent machine can be taken back at any time): see docs/blind.md.
set -u
minutes=${1:?usage: gpu_blind_run.sh MINUTES [overrides...]}
shift
out=${OUT:-/tmp/blind_gpu}
run=${RUN_DIR:-/tmp/blind_gpu_run}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
python recipes/train.py +stage=blind algo=ppo_gpu device=cuda:0 terrain@env.terrain=stairs env.terrain.chamfer=0 \
  env.curriculum.enabled=true env.curriculum.mode=performance env.curriculum.flat_steps=20000000 \
  "+env.curriculum.levels=[0.05,0.075,0.10,0.13,0.16,0.19,0.21,0.23]" +env.curriculum.min_height=0.05 \
  env.curriculum.init_max_level=0 "env.terrain.mix={flat:0.1,stairs_up:0.45,stairs_down:0.45}" \
  +env.reward_scales.forward_overshoot=-60 \
  train.max_minutes="$minutes" train.checkpoint_every=20 hydra.run.dir="$run" "$@" > "$out/train.log" 2>&1
policy=$run/export/policy.pt
cp "$policy" "$run/export/policy.json" "$out/"
tar czf "$out/run_logs.tar.gz" -C "$run" logs
python recipes/evaluate.py --checkpoint "$policy" --episodes 100 --num-envs 100 --device cuda:0 \
  --output "$out/eval_flat_sampled.json" >> "$out/eval.log" 2>&1   # commands drawn as in training
for vx in 0.35 0.45 0.55; do
  python recipes/evaluate.py --checkpoint "$policy" --episodes 100 --num-envs 100 --command "$vx" 0 \
    --device cuda:0 --output "$out/eval_flat_cmd$vx.json" >> "$out/eval.log" 2>&1
done
python recipes/evaluate.py --checkpoint "$policy" --terrain stairs --kinds stairs_up stairs_down \
  --stair-height 0.10 0.17 --episodes 100 --num-envs 100 --device cuda:0 --output "$out/eval_stairs.json" \
  >> "$out/eval.log" 2>&1
python recipes/evaluate.py --checkpoint "$policy" --terrain stairs --kinds stairs_up stairs_down \
  --stair-height 0.05 0.075 --episodes 100 --num-envs 100 --device cuda:0 --output "$out/eval_stairs_low.json" \
  >> "$out/eval.log" 2>&1   # 5-7.5 cm: does it climb at all (height_change per kind)?
echo "done: $out" >> "$out/train.log"
