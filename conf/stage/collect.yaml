# @package _global_
# Collect rollout logs with a deployed system (torchloco/trainers/collect.py): policy + g_0 (day 0), or a
# vision system file (lookahead policy + g_0 + g_i), walks env.num_envs robots with the egocentric camera;
# one native log per robot-episode under collect.out_dir, labelled later by +stage=cms from g_0's estimates.
#   python recipes/train.py +stage=collect collect.policy=runs/adaptation/<date>/checkpoints/ckpt_<frames>.pt \
#       terrain@env.terrain=stairs collect.seconds=120
#   python recipes/train.py +stage=cms data.logs=[<run_dir>/logs] cms.vision.width_mult=0.5 cms.vision.height=60 cms.vision.width=80
defaults:
  - /env: default
  - _self_

stage: collect

env:
  num_envs: 512              # robots; fewer pay the physics' fixed cost per step more often (docs/cms.md, the rate)
  # 48 x 36: 4:3 like the released 240 x 320 crop, and the smallest such frame on which g_i's
  # ShuffleNetV2 (stride 32) still keeps two rows of features, near and far terrain, as at 64 x 48;
  # the CPU renderer's cost grows with the pixels and sets the collection rate (docs/cms.md).
  # g_i is trained at this size (cms.vision.height=36 cms.vision.width=48), and a vision system
  # refuses a camera of another size.
  camera: {width: 48, height: 36}
  camera_rate: 15.0          # [Hz] the released frame spacing (current, -4, -8) assumes 15 Hz

collect:
  policy: null               # required: adaptation checkpoint / export (policy + g_0), a vision system .json, pretrained:NAME
  out_dir: ${run_dir}/logs   # one run folder per robot-episode
  seconds: 60.0              # [s] simulated per robot
  max_episodes: null         # stop once this many episodes have ended
  name_prefix: null          # run names <prefix>ep<episode id>; null: sim_<date-time>_s<seed>_ (unique across days)
  keep_partial: true         # also write the episodes still running when the time is up
  log_privileged: true       # privileged terrain beside the latents, under priv_log/ (analysis only; labels never read it)
  allow_privileged: false    # run a policy that reads privileged inputs (analysis only: its latents are privileged)
  authors: false             # also write each run in the authors' CSV + JPEG format under <out_dir>/authors/
  deterministic: true        # mean actions
  num_workers: auto          # env processes (env.num_envs must split over them); auto: one per CPU core
  kinds: null                # restrict env.terrain.mix, e.g. [stairs_up]
  stair_height: null         # [low, high] riser range [m]
  command: null              # fixed [vx m/s, wz rad/s]; null: the env's command distribution
  chunk_steps: 2000
