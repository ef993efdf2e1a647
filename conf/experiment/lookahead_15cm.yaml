# @package _global_
# The lookahead policy pi(x_t, z_t, gamma_t, gamma_{t+dt}) at d = 15 cm on the paper's terrain, one GPU:
#   python recipes/train.py +experiment=lookahead_15cm
#   python recipes/train.py +experiment=lookahead_15cm train.resume=<run>/checkpoints/ckpt_<frames>.pt   # next segment
# mu and delta come frozen from pretrained:blind_mixed_ckpt (the checkpoint behind pretrained:blind_mixed), the
# stairs policy trained on this same terrain (+experiment=blind_mixed_gpu), so that Table I's 0 cm row sees the
# terrain of the others; the checkpoint brings its critic, so no critic warm-up. The actor starts as that blind actor (its
# gamma_{t+dt} weights at zero), so it begins where the blind policy stands and needs far fewer frames
# than a fresh one. The actor has the paper's size, [256, 128]: the blind actor's [128, 128] is widened
# around its copy (the new units read every input, gamma_{t+dt} included, and the next layer reads them
# through zero weights), so it still acts exactly as the blind one at the start. Table I (+experiment=table1)
# uses this start for every distance. model.lookahead_actor_hidden=[128,128] is the released size.
# Terrain: the paper's mix of fractal ground, inclines and stairs with 10% flat (conf/terrain/mixed.yaml);
# no flat phase (the blind policy already walks), and every world climbs its own riser levels from
# 10 cm (performance curriculum). Rewards and actuation as the blind_stairs teacher was trained
# (tools/gpu_blind_run.sh): 8192 robots, action scale (0.45, 0.8, 0.8), the overshoot and low-trunk terms.
# Budget: 35 M frames (179 iterations, 3.6-3.7 minutes of training on one H100 or H200), in frames so that
# every Table I row gets the same whatever the GPU.
defaults:
  - /stage: lookahead
  - override /algo: ppo_gpu
  - override /terrain@env.terrain: mixed
  - _self_

device: auto
algo:
  num_envs: 8192
  minibatches: 8           # 24.6k frames each, as the blind GPU run
env:
  lookahead: 0.15          # [m] d
  action_scale: [0.45, 0.8, 0.8]
  reward_scales: {forward_overshoot: -60, flat_low_trunk: -600}
  curriculum:
    enabled: true
    mode: performance
    flat_steps: 0
    init_max_level: 0
model:
  lookahead_actor_hidden: [256, 128]   # the paper's pi; widened from the blind actor's [128, 128]
train:
  init_from: pretrained:blind_mixed_ckpt
  init_actor_from_blind: true
  max_frames: 35000000
  max_total_minutes: null  # train.max_minutes=N caps one segment (a short GPU slice); train.resume goes on
  checkpoint_every: 40
  keep_last: 5
