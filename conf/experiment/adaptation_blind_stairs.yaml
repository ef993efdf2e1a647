# @package _global_
# g_0 for the shipped stairs policy (pretrained:blind_stairs) on one GPU: the result of docs/adaptation.md.
#   python recipes/train.py +experiment=adaptation_blind_stairs
# The terrain is the teacher's: stairs up and down (45% each, no chamfers) and 10% flat ground, risers
# 5-20 cm (the teacher's curriculum ran from 5 cm and its up-stairs worlds ended near 18 cm on average).
defaults:
  - /stage: adaptation
  - override /terrain@env.terrain: stairs
  - _self_

device: auto
env:
  num_envs: 4096
  terrain:
    chamfer: 0.0
    mix: {flat: 0.1, stairs_up: 0.45, stairs_down: 0.45}
    step_height: [0.05, 0.20]

train:
  init_from: pretrained:blind_stairs
  max_frames: 60000000     # ~610 iterations of 98k frames; the learning rate is 5e-5 after 400
  max_minutes: 7            # the clock starts after the first iteration (kernel compilation); <= 10 minutes in all
