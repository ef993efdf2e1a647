# @package _global_
# g_0 for pretrained:blind_stairs on a 2-core CPU within an hour: the recipe of adaptation_blind_stairs
# with a quarter of the robots (two env workers of 512). The 2-core machine collects about 3k steps/s
# with the history and g_0 in the loop, so the run is ~400 iterations of 24.6k frames: the released
# schedule in iterations (StepLR every 200, one pass of four minibatches).
#   python recipes/train.py +experiment=adaptation_blind_stairs_cpu
defaults:
  - adaptation_blind_stairs
  - _self_

device: cpu
env:
  num_envs: 1024
train:
  num_workers: 2
  max_frames: 10000000
  max_minutes: 55
