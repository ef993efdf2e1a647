# @package _global_
# PPO fine-tune of pretrained:blind_stairs_g0's head behind its frozen g_0, on a 2-core CPU: the stairs
# recipe of the shipped teacher (blind_stairs_gpu) at its end, 512 robots in two env workers.
#   python recipes/train.py +experiment=student_blind_stairs_cpu
#   python benchmarks/blind_goal.py --checkpoint <run_dir>/export/policy.pt --dir <dir>
# Terrain, rewards and actuation as the teacher was trained at its end: stairs up and down with 10% flat,
# no flat phase, worlds spread over every riser level (the teacher's curriculum ended there), flat_low_trunk
# at -600. The export is the checkpoint chosen by the goal's screen (+select=goal) from the last three kept.
defaults:
  - /stage: student
  - /select: goal
  - override /terrain@env.terrain: stairs
  - _self_

device: cpu
algo:
  num_envs: 512
  steps_per_env: 24
  minibatches: 4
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
  num_workers: 2
  max_frames: 3000000      # 244 iterations of 12,288 frames
  checkpoint_every: 40
  keep_last: 3
select:
  last: 3
