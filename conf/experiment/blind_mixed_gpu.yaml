# @package _global_
# The blind policy on the paper's terrain (fractal ground, inclines, stairs and 10% flat), one GPU: the
# teacher of the lookahead policies of Table I, whose 0 cm row must see the same terrain as the others.
#   python recipes/train.py +experiment=blind_mixed_gpu
#   python recipes/train.py +experiment=lookahead_15cm train.init_from=<run_dir>/export/policy.pt
# pretrained:blind_stairs never saw fractal ground and walks it in 3% of the episodes. Here it goes on
# training (mu, delta and the actor, train.init_from) on conf/terrain/mixed.yaml's mix, held on the stairs by
# the imitation term to the actions it takes there (algo.imitation.reference=init_from, stairs kinds only),
# so that PPO learns fractal ground without unlearning the climb. Terrain, rewards and actuation otherwise as
# the stairs policy's recipe (blind_stairs_gpu) at its end: no flat phase, worlds spread over every riser
# level, flat_low_trunk at -600. The export is the checkpoint chosen by the goal's screen (+select=goal), scored
# on the mixed terrain instead of the stairs.
defaults:
  - blind_stairs_gpu
  - /select: goal
  - /terrain@select.terrains.mixed: mixed
  - _self_

select:
  last: 4
  tests:
    mixed: {terrain: mixed}
  score: mixed
algo:
  desired_kl: 0.005          # a fine-tune: half the blind recipe's steps, as the lookahead stage
  min_lr: 1.0e-6
  imitation:
    enabled: true
    reference: init_from
    rl_weight: 1.0
    imitation_weight: 20.0   # x the mean squared difference of the action means, as the lookahead stage
env:
  terrain:                   # conf/terrain/mixed.yaml (the rough ground's size and scale are the defaults)
    chamfer: 0.025
    mix: {flat: 0.1, stairs_up: 0.25, stairs_down: 0.35, incline_up: 0.05, incline_down: 0.05, rough: 0.2}
  imitation_kinds: [stairs_up, stairs_down]
  reward_scales: {forward_overshoot: -60, flat_low_trunk: -600}
  curriculum:
    flat_steps: 0
    init_max_level: 7        # each world starts at a level drawn from all 8, as the shipped policy's ended
train:
  init_from: pretrained:blind_stairs
  critic_warmup_iterations: 20   # an export carries no critic: the first 20 iterations train a fresh one alone
  max_frames: 58982400           # 300 iterations of 196,608 frames
  reward_schedule: []
  checkpoint_every: 20
  keep_last: 6
