# @package _global_
# Cross-modal supervision: train the vision module g_i on rollout logs.
#   python recipes/train.py +stage=cms data.logs=[logs/day1,logs/day2]
# Fine-tune (prism test): ... cms.finetune.checkpoint=runs/.../vision_best.pt cms.finetune.last_k=3
stage: cms

data:
  logs: []                  # run folders, or folders of runs (native memmap or the authors' CSV + JPEG)
  buffer_dir: null          # persist the CMS buffer here and extend it run by run (lifelong); null: scratch only
  buffer_capacity: 200000   # [samples] the buffer never overwrites; raise it when full
  val_runs: []              # validation run names; empty: a seeded val_fraction of the runs
  val_fraction: 0.2         # the split is by run, never by frame; 0: no validation
  frame_spacing: 4          # [frames] stacked frames: current, -4, -8 (released, 15 fps)
  history: 50               # [steps] IMU + command history
  smooth_window: 41         # [steps] Savitzky-Golay on the unshifted columns (released); <= 1 disables
  smooth_order: 3
  smooth_shifted: false     # released: the shifted gamma column is not smoothed
  labels:
    mode: distance          # distance (default) | time (released rule)
    distance: 0.15          # [m] lookahead along the heading
    shift: 0.8              # [s] time mode, and the fallback for logs without velocity
    velocity_source: auto   # auto (odometry > base velocity > time mode) | odometry | base_lin_vel | command

cms:
  out_dir: ${run_dir}       # checkpoint vision_best.pt, CSV logs under cms/
  num_threads: null         # torch CPU threads; null: torch's default
  epochs: 80
  vision:
    width_mult: "1.0"       # ShuffleNetV2 width: "1.0" (released) or "0.5"
    height: 240             # [px] input resolution (released 240 x 320; smaller for simulated cameras)
    width: 320
    targets: [z, gamma_t, gamma_ahead]   # any subset, predicted in this order
  optim:
    lr: 5.0e-3
    weight_decay: 5.0e-4
    batch_size: 32
    milestones: [0.3, 0.7]  # fractions of the epochs where the lr is multiplied by gamma
    gamma: 0.1
  finetune:
    checkpoint: null        # a CMS checkpoint to start from: enables fine-tune mode
    last_k: null            # train only the last k layers (3 for the prism test); null: all
    epochs: 10
    keep_stats: true        # keep the checkpoint's target statistics
