# @package _global_
# Table I on a 2-core CPU, on the stairs terrain of pretrained:blind_stairs: every lookahead row is
# +experiment=lookahead_stairs_15cm_cpu at its own distance (3 M frames, the anchored fine-tune from
# the blind actor, training seed 0); the 0 cm row is pretrained:blind_stairs itself.
#   python recipes/table1.py +experiment=table1_stairs_cpu      # 98 minutes on the 2-core CPU beside other work
# The lookahead recipe's settings were chosen on evaluation seeds 0 and 1, so the table is evaluated on
# seeds 2-4. The paper's table comes from its mixed terrain (fractal ground, inclines, stairs), which this
# teacher never saw: here the stairs column is the comparison, the mixed column shows what a stairs-only
# teacher does off its terrain.
defaults:
  - lookahead_stairs_15cm_cpu
  - /table1: default
  - _self_

stage: table1
table1:
  eval_seeds: [2, 3, 4]
  tests:                   # the training fall rules, as the recorded table (experiments/table1_stairs_cpu) was measured
    stairs: {terminations: training}
    mixed: {terminations: training}
  out_dir: runs/table1_stairs_cpu
