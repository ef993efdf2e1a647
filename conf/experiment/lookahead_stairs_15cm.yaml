# @package _global_
# The lookahead policy pi(x_t, z_t, gamma_t, gamma_{t+dt}) at d = 15 cm on its blind teacher's terrain,
# one GPU: the policy that the simulated CMS loop (docs/cms.md) drives with g_i's gamma_{t+dt}.
#   python recipes/train.py +experiment=lookahead_stairs_15cm
# mu and delta come frozen from pretrained:blind_stairs, so pretrained:blind_stairs_g0's g_0 estimates the
# latents this policy reads (z_t, gamma_t); the actor starts as the blind actor (its gamma_{t+dt} weights
# at zero) and learns to use the terrain ahead from there. lookahead_15cm is the same on the paper's
# mixed terrain (fractal ground, inclines, stairs), which this teacher never saw.
# Terrain, rewards and actuation as the teacher's recipe (blind_stairs_gpu) at its end: stairs up and down
# in equal shares and 10% flat ground, no chamfers, every world climbing its own riser levels
# (no flat phase: the blind policy already walks), flat_low_trunk at -600. The worlds start spread over every
# riser level, not at 5 cm: a run on low risers only forgets the high ones it is evaluated on.
defaults:
  - /stage: lookahead
  - override /algo: ppo_gpu
  - override /terrain@env.terrain: stairs
  - _self_

device: auto
algo:
  num_envs: 8192
  minibatches: 8           # 24.6k frames each, as the blind GPU run
env:
  lookahead: 0.15          # [m] d
  action_scale: [0.45, 0.8, 0.8]
  reward_scales: {forward_overshoot: -60, flat_low_trunk: -600}
  terrain:
    chamfer: 0.0
    mix: {flat: 0.1, stairs_up: 0.45, stairs_down: 0.45}
  curriculum:
    enabled: true
    mode: performance
    flat_steps: 0
    levels: [0.05, 0.075, 0.10, 0.13, 0.16, 0.19, 0.21, 0.23]   # [m] risers
    min_height: 0.05       # [m]
    init_max_level: 7      # each world starts at a level drawn from all 8: the teacher's worlds ended near 0.2 m
model:
  lookahead_actor_hidden: [128, 128]   # = the blind actor's, for the blind start
train:
  init_from: pretrained:blind_stairs
  init_actor_from_blind: true
  max_frames: 200000000
  max_total_minutes: 7.5   # of training, the first iteration included: one lent-GPU call with setup and export
  checkpoint_every: 40
  keep_last: 3
