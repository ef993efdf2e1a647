# @package _global_
# student_blind_stairs_gpu on a 2-core CPU: 512 robots in two env workers (one per core) and a budget in
# frames, as the other fine-tunes on the CPU (blind_stairs_proprio_cpu, lookahead_stairs_15cm_cpu).
#   python recipes/train.py +experiment=student_blind_stairs_cpu
#   python benchmarks/blind_goal.py --checkpoint <run_dir>/export/policy.pt --dir <dir>
defaults:
  - student_blind_stairs_gpu
  - _self_

device: cpu
algo:
  num_envs: 512
  steps_per_env: 24
  minibatches: 4
train:
  num_workers: 2
  max_frames: 3000000      # 244 iterations of 12,288 frames
  checkpoint_every: 40
  keep_last: 3
select:
  last: 3                  # 9 evaluations of 100 episodes at the end, a few minutes on 2 cores
