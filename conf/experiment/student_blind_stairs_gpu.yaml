# @package _global_
# PPO fine-tune of pretrained:blind_stairs_g0's head behind its frozen g_0 on one GPU (a few minutes):
#   python recipes/train.py +experiment=student_blind_stairs_gpu
#   python benchmarks/blind_goal.py --checkpoint <run_dir>/export/policy.pt --dir <dir>
# DAgger fits g_0 to the teacher's latents; the head was trained on the exact ones, and on stairs g_0 can
# only guess the riser ahead until the feet touch it. Here the head learns to act on g_0's estimates, on
# the terrain, rewards and actuation the teacher (blind_stairs_gpu) had at the end of its run: stairs up
# and down with 10% flat, no flat phase, worlds spread over every riser level, flat_low_trunk at -600.
# 8192 robots and 8 minibatches, as the teacher. An export carries no critic: a fresh one trains alone for
# 20 iterations first. The export is the checkpoint chosen by the goal's screen (+select=goal).
defaults:
  - /stage: student
  - /select: goal
  - override /terrain@env.terrain: stairs
  - _self_

device: auto
algo:
  num_envs: 8192
  minibatches: 8
env:
  action_scale: [0.45, 0.8, 0.8]
  reward_scales: {forward_overshoot: -60, flat_low_trunk: -600}
  terrain:
    chamfer: 0.0
    mix: {flat: 0.1, stairs_up: 0.45, stairs_down: 0.45}
  curriculum:
    enabled: true
    mode: performance
    flat_steps: 0
    levels: [0.05, 0.075, 0.10, 0.13, 0.16, 0.19, 0.21, 0.23]   # [m] risers, as blind_stairs_gpu
    min_height: 0.05
    init_max_level: 7
train:
  init_from: pretrained:blind_stairs_g0
  max_frames: 39321600     # 200 iterations of 196,608 frames
  checkpoint_every: 20
  keep_last: 6
