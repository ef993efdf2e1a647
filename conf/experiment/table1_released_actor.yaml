# @package _global_
# Table I at the released actor size, [128, 128] (the blind actor copied as it is, no new units): the table
# in docs/lookahead.md ("Result on one GPU") and pretrained:lookahead_15cm, its 15 cm row. Otherwise
# +experiment=table1 (which trains the paper's [256, 128]), in its own folder.
#   python recipes/table1.py +experiment=table1_released_actor
defaults:
  - table1
  - _self_

model:
  lookahead_actor_hidden: [128, 128]
table1:
  out_dir: runs/table1_released_actor
