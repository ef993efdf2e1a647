# @package _global_
# Stage 2: freeze mu and delta (from the blind run), PPO trains pi(x_t, z_t, gamma_t, gamma_{t+dt}).
defaults:
  - /model: released
  - /algo: ppo_released
  - /env: default
  - _self_

stage: lookahead

env:
  num_envs: ${algo.num_envs}

train:
  max_frames: 1500000000
  max_minutes: null
  max_total_minutes: null
  checkpoint_every: 50
  keep_last: 5
  resume: null
  init_from: null              # required: the blind checkpoint, e.g. train.init_from=runs/blind/<date>/checkpoints/ckpt_<frames>.pt
  export: true
  num_workers: auto
  loggers: [csv, tensorboard]
  env_module: torchloco.envs.make
  log_every: 1
