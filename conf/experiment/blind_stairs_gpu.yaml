# @package _global_
# The blind policy on stairs on one GPU in about 18 minutes: the README's GPU stairs result, in one command.
#   python recipes/train.py +experiment=blind_stairs_gpu
#   python recipes/evaluate.py --checkpoint <run_dir>/export/policy.pt --command 0.45 0
#   python recipes/evaluate.py --checkpoint <run_dir>/export/policy.pt --terrain stairs \
#     --kinds stairs_up stairs_down --stair-height 0.10 0.17
# The headline figure is what the final policy of this command (<run_dir>/export/policy.pt) gives on those
# evaluations: no checkpoint is chosen from the kept ones.
#
# 8192 robots, 8 minibatches of 24.6k frames: the step is bound by the host, so twice the robots of 4096
# gave ~1.3x the frames/s. Stairs up and down in equal shares (the evaluation's) beside 10% flat ground,
# without chamfers. Flat ground for the first 40 M frames (200 iterations), then every world climbs its
# own riser levels from 5 cm (performance curriculum): a robot that cannot climb 10 cm gets lower steps,
# and a start spread over higher levels made robots climb far less on low steps.
# Thighs and calves move 0.8 rad per unit action (hips 0.45): at 0.45 a swing foot cannot clear a 10-17 cm
# riser (docs/blind.md#what-an-action-means). forward_overshoot keeps the robots from running faster than
# asked; flat_low_trunk keeps the trunk of a stairs policy from sagging on flat ground into the 0.24 m
# height rule (torchloco/envs/rewards.py). The term goes from -200 to -600 at the iteration that reaches
# 204,472,320 frames (train.reward_schedule): the policy behind the README's figure was trained at -200
# to there and at -600 for the rest of its budget.
# The budget is 220,200,960 frames (iteration 1120), the frames behind pretrained:blind_stairs: a frame
# budget gives the same policy on any GPU, where a time budget stops an H200 later than an H100. About 18
# minutes of training on one H100 (~2 more for Warp to compile its kernels on a fresh machine); 12
# checkpoints 40 iterations (~8 M frames) apart are kept, to resume from (train.resume=PATH: a lent
# machine's call runs 10 minutes at most).
defaults:
  - /stage: blind
  - override /algo: ppo_gpu
  - override /terrain@env.terrain: stairs
  - _self_

device: auto
algo:
  num_envs: 8192
  minibatches: 8
env:
  action_scale: [0.45, 0.8, 0.8]
  reward_scales: {forward_overshoot: -60, flat_low_trunk: -200}
  terrain:
    chamfer: 0.0
    mix: {flat: 0.1, stairs_up: 0.45, stairs_down: 0.45}
  curriculum:
    enabled: true
    mode: performance
    flat_steps: 40000000
    levels: [0.05, 0.075, 0.10, 0.13, 0.16, 0.19, 0.21, 0.23]   # [m] risers
    min_height: 0.05       # [m]
    init_max_level: 0
train:
  max_frames: 220200960   # iteration 1120 of 196,608 frames
  checkpoint_every: 40
  keep_last: 12
  reward_schedule:
    - {frames: 204472320, scales: {flat_low_trunk: -600}}   # iteration 1040 of 196,608 frames
