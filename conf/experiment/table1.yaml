# @package _global_
# Table I (lookahead 0 / 5 / 15 / 25 / 35 cm) on one GPU: every lookahead run is +experiment=lookahead_15cm
# at its own distance, with the same budget, seed and blind start; the 0 cm row is their start,
# pretrained:blind_mixed_ckpt (the checkpoint of pretrained:blind_mixed).
#   python recipes/table1.py +experiment=table1
#   python recipes/table1.py +experiment=table1 train.max_minutes=5    # each training segment at most 5 min: call again to go on
# Each policy is evaluated on stairs 10-17 cm up and down and on the mixed terrain, 100 episodes on 3 seeds.
defaults:
  - lookahead_15cm
  - /table1: default
  - _self_

stage: table1
table1:
  out_dir: runs/table1_lookahead
