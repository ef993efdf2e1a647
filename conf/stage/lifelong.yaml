# @package _global_
# Lifelong CMS (torchloco/trainers/lifelong.py, docs/cms.md#lifelong-learning-day-after-day): each day the latest
# system walks the training staircases and logs what it sees, g_i is trained from scratch on everything collected
# so far, and the vision system is evaluated on held-out staircases. Day 0 deploys lifelong.policy (policy + g_0,
# no vision); later days lifelong.vision_policy (a lookahead policy + g_0) with the previous day's g_i.
#   python recipes/train.py +stage=lifelong lifelong.vision_policy=runs/adaptation/<date>/checkpoints/ckpt_<frames>.pt
#   python recipes/train.py +stage=lifelong lifelong.vision_policy=... run_dir=runs/lifelong/<date>   # resume
# Sized for the 2-core CPU (not yet timed at these sizes; docs/cms.md has the rates they come from and a GPU command).
defaults:
  - /env: default
  - /stage/cms              # the data: and cms: nodes (label rule, ShuffleNetV2, optimiser), set below
  - override /terrain@env.terrain: stairs
  - _self_

stage: lifelong

env:
  num_envs: 64              # robots per collection
  camera: {width: 48, height: 36}   # g_i's input size (conf/stage/collect.yaml says why 48 x 36)
  camera_rate: 15.0         # [Hz] frames current, -4, -8 (data.frame_spacing) at the released rate
  # The training staircases: the stairs preset's treads (0.30-0.60 m); risers via lifelong.collect.stair_height.

lifelong:
  days: 3
  policy: pretrained:blind_stairs_g0   # day 0: a policy behind g_0, no vision (an adaptation checkpoint / export)
  vision_policy: null       # required: a lookahead policy behind g_0 (adaptation stage on a lookahead teacher)
  baseline: true            # also evaluate lifelong.policy on the held-out staircases (once, baseline/eval.json)
  ceiling: null             # the lookahead teacher of vision_policy (privileged gamma_{t+dt}), evaluated once
                            # beside the days (ceiling/eval.json): the line a perfect g_i would reach
  perfect_vision: false     # also vision_policy fed the simulator's gamma_{t+dt} instead of g_i's, once
                            # (perfect_vision/eval.json): the most a perfect g_i could give it behind its g_0
  untrained: false          # also vision_policy with an untrained g_i, once day 0 is collected (untrained/eval.json)
  collect:                  # each day's collection (collect-stage fields; seed = seed + day)
    seconds: 10.0           # [s] simulated per robot: 64 x 10 s = 640 robot-s (about 10 min of data) a day
    kinds: [stairs_up, stairs_down]
    stair_height: [0.10, 0.17]
    num_workers: auto       # one env process per core on the CPU
  heldout:                  # where each day's system is evaluated: staircases the collection never walks
    seed: 1000              # another seed than every collection's (seed .. seed + days - 1); a list: each
                            # seed's episodes, and their mean
    kinds: [stairs_up, stairs_down]
    stair_height: [0.10, 0.17]    # [m] the issue's 10-17 cm, drawn anew with the held-out seed
    step_lengths: [0.35, 0.45, 0.55]   # [m] treads between the training ones (0.30, 0.40, 0.50, 0.60)
    episodes: 64
    num_envs: 64
    num_workers: auto
    command: null           # null: the env's stairs commands (vx 0.4-0.5 m/s)
    terminations: training  # what ends an episode: the env's rules (yaw limit included); released: the
                            # released evaluation's, as Table I and the paper's simulated numbers

data:
  val_fraction: 0.2         # by run (robot-episode): the validation CMS error per day

cms:
  epochs: 10
  vision:
    width_mult: "0.5"
    height: ${env.camera.height}
    width: ${env.camera.width}
    targets: [gamma_ahead]  # the system reads only gamma_{t+dt} from g_i (z_t and gamma_t come from g_0)
  optim:
    batch_size: 256         # on the CPU a batch of 32 spends its time in per-layer overhead (docs/cms.md)
