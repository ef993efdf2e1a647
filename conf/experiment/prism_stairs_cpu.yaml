# @package _global_
# The prism test on the 2-core CPU (docs/cms.md#the-prism-test), on the last vision system of
# +experiment=lifelong_stairs_cpu (run that first, with the same seed): the camera turned by 0.52 rad,
# g_i's last 3 layers fine-tuned trial by trial, then the camera turned back.
#   python recipes/train.py +experiment=lifelong_stairs_cpu && python recipes/train.py +experiment=prism_stairs_cpu
defaults:
  - /stage: prism
  - _self_

device: cpu
run_dir: runs/prism_stairs_cpu/seed_${seed}
prism:
  system: runs/lifelong_stairs_cpu/seed_${seed}/day_02/system.json
