# @package _global_
# g_0 for the blind policy on the paper's terrain (pretrained:blind_mixed), one GPU: the day-0 system of the
# CMS loop on that terrain (lifelong_mixed), whose vision days drive pretrained:lookahead_15cm_g0.
#   python recipes/train.py +experiment=adaptation_blind_mixed
# pretrained:blind_mixed_g0 is this preset's export. Terrain, budget and schedule are those of
# adaptation_lookahead_15cm: the two g_0s of the loop are fitted alike.
defaults:
  - adaptation_lookahead_15cm
  - _self_

train:
  init_from: pretrained:blind_mixed
