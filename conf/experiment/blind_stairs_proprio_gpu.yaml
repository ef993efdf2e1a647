# @package _global_
# pretrained:blind_stairs trained on with a mu that never reads the base velocity: a teacher for a g_0 that
# must estimate z_t from proprioception alone. One GPU, a few minutes.
#   python recipes/train.py +experiment=blind_stairs_proprio_gpu
#   python recipes/train.py +experiment=adaptation_blind_stairs_cpu train.init_from=<run_dir>/export/policy.pt
# The released e_t ends in the filtered base velocity (vx, vy, wz), which no robot measures, and the shipped
# stairs policy leans on it: with that part of e_t held at its mean it climbs 32-35% of the 10-17 cm stairs
# instead of 72-77%, and its g_0, which has to guess it from joint readings, climbs at best 57%
# (docs/adaptation.md). Here mu reads those three values at their running mean (model.mu_ignores; the
# critic still reads all of e_t), and mu, delta and the actor go on training from the shipped policy
# (train.init_from), held by the imitation term to the actions the shipped policy takes with all of e_t
# (algo.imitation.reference=init_from): PPO where the velocity is not needed, distillation where it was.
# Terrain, rewards and actuation as the shipped policy's recipe (blind_stairs_gpu) at its end: no flat phase,
# worlds spread over every riser level, flat_low_trunk at -600. The export is the checkpoint chosen by the
# goal's screen (+select=goal) from the last kept ones. One run on an H200 (7.6 minutes): a teacher that climbs
# 69% of the 10-17 cm stairs (the shipped one 74.6%), whose g_0 has half the latent error of the shipped
# teacher's (docs/adaptation_variants.md#a-teacher-blind-to-the-base-velocity); the CPU preset's 3 M frames give 46%.
defaults:
  - blind_stairs_gpu
  - /select: goal
  - _self_

model:
  mu_ignores: [base_velocity]
algo:
  desired_kl: 0.005          # a fine-tune: half the blind recipe's steps, as the lookahead stage
  min_lr: 1.0e-6
  imitation:
    enabled: true
    reference: init_from
    rl_weight: 1.0
    imitation_weight: 20.0   # x the mean squared difference of the action means, as the lookahead stage
env:
  imitation_kinds: [flat, stairs_up, stairs_down, incline_up, incline_down, rough]
  reward_scales: {forward_overshoot: -60, flat_low_trunk: -600}
  curriculum:
    flat_steps: 0
    init_max_level: 7        # each world starts at a level drawn from all 8, as the shipped policy's ended
train:
  init_from: pretrained:blind_stairs
  critic_warmup_iterations: 20   # an export carries no critic: the first 20 iterations train a fresh one alone
  max_frames: 39321600           # 200 iterations of 196,608 frames
  reward_schedule: []
  checkpoint_every: 20
  keep_last: 6
