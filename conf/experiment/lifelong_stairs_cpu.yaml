# @package _global_
# The simulated CMS loop on the 2-core CPU (docs/cms.md#lifelong-learning-day-after-day): day 0 walks
# pretrained:blind_stairs_g0 (no vision) on the training staircases; each day g_i is trained on everything
# collected so far and drives the lookahead policy pretrained:lookahead_stairs_15cm_g0 on held-out staircases,
# beside the day-0 policy (the baseline), the lookahead teacher with the simulator's gamma_{t+dt} (the ceiling) and
# the vision system with an untrained g_i.
#   python recipes/train.py +experiment=lifelong_stairs_cpu
#   python recipes/train.py +experiment=lifelong_stairs_cpu seed=1   # another seed, in runs/lifelong_stairs_cpu/seed_1
defaults:
  - /stage: lifelong
  - _self_

device: cpu
run_dir: runs/lifelong_stairs_cpu/seed_${seed}
lifelong:
  policy: pretrained:blind_stairs_g0
  vision_policy: pretrained:lookahead_stairs_15cm_g0
  ceiling: pretrained:lookahead_stairs_15cm
  untrained: true
