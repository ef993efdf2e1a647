# @package _global_
# Evaluate a trained policy (torchloco/eval/run.py): deterministic (mean) actions, exactly
# eval.episodes finished episodes, curriculum off. Prints one JSON line of metrics.
#   python recipes/train.py +stage=eval eval.checkpoint=runs/blind/<date>/checkpoints/ckpt_<frames>.pt
#   python recipes/train.py +stage=eval eval.checkpoint=PATH terrain@env.terrain=stairs eval.stair_height=[0.10,0.17]
# (recipes/evaluate.py is the same with plain flags.)
defaults:
  - /env: default
  - /model: released       # only used when a checkpoint carries no model config
  - _self_

stage: eval

env:
  episode_length: 1200     # control steps; success = lasting >= eval.success_fraction of them

eval:
  checkpoint: null         # required: PPO checkpoint (checkpoints/ckpt_*.pt) or exported export/policy.pt
  episodes: 100            # finished episodes counted (each env runs until it has finished its share)
  num_envs: null           # robots at once; null: min(episodes, 128) -- each env keeps its terrain
  num_workers: 1           # env processes (num_envs must split over them)
  kinds: null              # restrict env.terrain.mix to these kinds, e.g. [stairs_up]
  stair_height: null       # [low, high] riser range [m], e.g. [0.10, 0.17]
  command: null            # fixed [vx m/s, wz rad/s]; null: the env's command distribution
  success_fraction: 0.99
  deterministic: true      # mean action; false samples from the policy
  terminations: training   # what ends an episode: training (env.terminations) or released (the released evaluation's rules)
  terrain_name: null       # label in the report (default: the terrain group chosen)
  episodes_csv: null       # one row per episode
  output: null             # also write the summary JSON here
  video: null              # mp4 of one robot (camera + side view), e.g. docs/figures/blind_stairs.mp4
  strip: null              # PNG strip of one robot (camera frames + side and top views)
  camera: {width: 160, height: 120}   # egocentric camera of the recorded robot; null: plots only
  record_steps: null       # control steps recorded (null: the episode length; stops at a fall)
  record_kind: null        # terrain kind of the recorded robot (null: first of kinds / largest share)
  record_seed: null
