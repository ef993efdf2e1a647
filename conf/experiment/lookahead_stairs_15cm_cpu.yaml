# @package _global_
# lookahead_stairs_15cm on a 2-core CPU: the lookahead policy the simulated CMS loop drives, where no GPU is at hand.
#   python recipes/train.py +experiment=lookahead_stairs_15cm_cpu
# The same start (the blind actor of pretrained:blind_stairs, mu and delta frozen), terrain and rewards;
# 512 robots in two env workers (one per core) and 24-step rollouts as the CPU blind recipe
# (blind_flat_cpu), and a budget in frames, so that a busy machine takes longer but trains the same policy.
defaults:
  - lookahead_stairs_15cm
  - _self_

device: cpu
algo:
  num_envs: 512
  steps_per_env: 24
  minibatches: 4
train:
  num_workers: 2
  max_frames: 3000000      # 244 iterations of 12,288 frames
  max_total_minutes: null
  checkpoint_every: 50
