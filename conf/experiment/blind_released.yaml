# @package _global_
# The blind stage with the authors' released PPO settings and its 1.5 B-frame budget (conf/stage/blind.yaml,
# conf/algo/ppo_released.yaml): 200 robots x 600 steps per iteration, on flat ground with the curriculum
# off (conf/env/default.yaml). About 95 hours on a 2-core CPU; for a first policy use blind_flat_cpu.
#   python recipes/train.py +experiment=blind_released
# The paper's terrain schedule (flat ground, then stairs level by level) needs a terrain preset and the
# curriculum on: terrain@env.terrain=mixed env.curriculum.enabled=true env.curriculum.flat_steps=500000000
defaults:
  - /stage: blind
  - _self_
