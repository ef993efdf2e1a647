# @package _global_
# The blind policy on flat ground on a 2-core CPU, ending by itself within 35 minutes: what `make train`
# runs on a machine without CUDA.
#   python recipes/train.py +experiment=blind_flat_cpu
#   python recipes/evaluate.py --checkpoint <run_dir>/export/policy.pt --command 0.45 0
# Large-batch PPO (ppo_gpu) with 512 robots in two env workers of 256 (one per core: Warp's CPU kernels
# are single-threaded) and 24-step rollouts, 12.3k frames per iteration. This recipe gave 100% success
# at 0.45 m/s on flat ground after 30 minutes of training (8 M frames).
# The budget is 31 minutes of training counted from its start, the first iteration included (on a fresh
# machine mostly Warp compiling its kernels, 1-2 minutes); the start-up before it and the final
# checkpoint, export and shutdown after it took 1.5 minutes on a busy 2-core machine, so the whole
# command stays within 35 minutes. A machine faster than ~5.4k frames/s stops at the frame budget first.
# The exported policy is the mean of the last 5 checkpoints (50 iterations, ~0.6 M frames apart; the
# recipe's own selection, train.export_average): two runs on a busy machine stopped at 6.6 M frames
# with final policies of 77% and 72-81% success at 0.45 m/s, and the mean of their last 5 gave 90% and
# 94-97% (100 episodes, seeds 0-1).
defaults:
  - /stage: blind
  - override /algo: ppo_gpu
  - _self_

device: cpu
algo:
  num_envs: 512
  steps_per_env: 24
train:
  num_workers: 2
  max_frames: 10000000
  max_total_minutes: 31
  checkpoint_every: 50
  keep_last: 0             # all 17 stay (under 1 MB each): benchmarks/time_to_walk.py finds when it first walked
  export_average: 5
