# @package _global_
# The blind stairs policy of blind_stairs_gpu, with a mu that never reads the base velocity: the teacher
# for a g_0 that must estimate z_t from proprioception alone.
#   python recipes/train.py +experiment=blind_stairs_proprio_gpu
# The released e_t ends in the filtered base velocity (vx, vy, wz), which no robot measures. The released-e_t
# teacher (pretrained:blind_stairs) leans on it: with that part of e_t held at its mean it climbs 32-35% of
# the 10-17 cm stairs instead of 72-77%, and g_0, which has to guess it from joint readings, climbs at best
# 57% (docs/adaptation.md). Here mu reads those three values as 0 (model.mu_ignores), so z_t holds only
# what proprioception can tell (contacts, payload, motor strength, friction); the critic still reads all
# of e_t. The run's export is chosen by the goal's screen (+select=goal, conf/select/goal.yaml) from its
# last 6 kept checkpoints, not taken from its final iteration: the final checkpoint of blind_stairs_gpu
# climbed 44-54% where a screened one of the same recipe climbs 72-77%.
defaults:
  - blind_stairs_gpu
  - /select: goal
  - _self_

model:
  mu_ignores: [base_velocity]
