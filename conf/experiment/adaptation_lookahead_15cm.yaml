# @package _global_
# g_0 for the lookahead policy on the paper's terrain (pretrained:lookahead_15cm), one GPU: the pair the
# vision system deploys (the CMS loop's proprioceptive labels and z_t, gamma_t).
#   python recipes/train.py +experiment=adaptation_lookahead_15cm
#   python recipes/train.py +experiment=adaptation_lookahead_15cm train.init_from=<lookahead run>/export/policy.pt
# The second line fits a g_0 to your own lookahead run. pretrained:lookahead_15cm_g0 is this preset's export
# (60 M frames, 3.8 minutes on one H100).
# The terrain is the teacher's (conf/terrain/mixed.yaml: fractal ground, inclines, stairs, 10% flat), the
# budget and schedule adaptation_blind_stairs's.
defaults:
  - /stage: adaptation
  - override /terrain@env.terrain: mixed
  - _self_

device: auto
env:
  num_envs: 4096
train:
  init_from: pretrained:lookahead_15cm
  max_frames: 60000000     # ~610 iterations of 98k frames; the learning rate is 5e-5 after 400
  max_minutes: 7            # the clock starts after the first iteration (kernel compilation); <= 10 minutes in all
