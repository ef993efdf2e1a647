# @package _global_
# The prism test (torchloco/trainers/prism.py, docs/cms.md#the-prism-test): turn the camera of a trained vision
# system by prism.yaw, evaluate, then per trial collect one trial's data with the turned camera, fine-tune only
# the last 3 layers of g_i for 10 epochs and evaluate; then turn the camera back and adapt again.
#   python recipes/train.py +stage=prism prism.system=runs/lifelong/<date>/day_02/system.json
# Sized for the 2-core CPU (not yet timed at these sizes; docs/cms.md gives a GPU-sized command).
defaults:
  - /env: default
  - /stage/cms              # the data: and cms: nodes; fine-tuning keeps the checkpoint's sample settings
  - override /terrain@env.terrain: stairs
  - _self_

stage: prism

env:
  num_envs: 32              # robots per trial
  camera: null              # null: the size g_i was trained on; a camera of another size or rate is an error
  camera_rate: 15.0

prism:
  system: null              # required: a vision system file, e.g. a lifelong day's system.json
  yaw: 0.52                 # [rad] the camera's turn (about 30 degrees), on top of env.camera.yaw
  trials: 3                 # per phase: turned, then turned back
  accumulate: true          # fine-tune on every trial of the phase so far (false: the trial's own data)
  collect:                  # one trial: 32 robots x 6 s = 192 robot-s with the turned camera
    seconds: 6.0
    kinds: [stairs_up, stairs_down]
    stair_height: [0.10, 0.17]
    num_workers: auto
  finetune:
    last_k: 3               # the head's three Linears; every other weight and BatchNorm statistic stays
    epochs: 10
  heldout:                  # as conf/stage/lifelong.yaml: another seed, other treads than the collections'
    seed: 1000
    kinds: [stairs_up, stairs_down]
    stair_height: [0.10, 0.17]
    step_lengths: [0.35, 0.45, 0.55]
    episodes: 64
    num_envs: 64
    num_workers: auto
    command: null
    terminations: training

data:
  val_fraction: 0.0         # a trial's data is small: train on all of it

cms:
  optim:
    batch_size: 64
