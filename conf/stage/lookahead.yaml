# @package _global_
# Stage 2: freeze mu and delta (from the blind run), PPO trains pi(x_t, z_t, gamma_t, gamma_{t+dt}).
#   python recipes/train.py +stage=lookahead train.init_from=pretrained:blind_stairs env.action_scale=[0.45,0.8,0.8]
#   python recipes/train.py +experiment=lookahead_15cm      # the paper's terrain, d = 15 cm, one GPU
# By default the actor starts as the blind actor (train.init_actor_from_blind): it acts exactly as the
# blind policy at the first step and learns to use gamma_{t+dt} from there (docs/lookahead.md).
defaults:
  - /model: released
  - /algo: ppo_released
  - /env: default
  - _self_

stage: lookahead

# Fine-tuning, not training from scratch: PPO continued on the blind policy's own reward drifts away from the
# skill it was chosen for (the teacher's run lost 24 points of stairs success over its last 46 M frames on a
# GPU; docs/lookahead.md), so the run is anchored to where it started (the imitation term towards a frozen
# copy of the start, on every sample) and takes half the blind recipe's steps (desired KL 0.005, and a floor
# low enough for the schedule to hold it).
algo:
  desired_kl: 0.005
  min_lr: 1.0e-6
  imitation:
    enabled: true
    reference: start
    rl_weight: 1.0
    imitation_weight: 20.0   # x the mean squared difference of the action means (the blind policy's std is 0.11-0.2)

env:
  num_envs: ${algo.num_envs}
  imitation_kinds: [flat, stairs_up, stairs_down, incline_up, incline_down, rough]   # the anchor holds everywhere

train:
  max_frames: 1500000000
  max_minutes: null
  max_total_minutes: null
  checkpoint_every: 50
  keep_last: 5
  resume: null
  init_from: null              # required: the blind policy, e.g. runs/blind/<date>/checkpoints/ckpt_<frames>.pt, its export or pretrained:blind_stairs
  init_actor_from_blind: true  # copy the blind actor (gamma_ahead weights at zero, proprio statistics, std) and its
                               # critic where the sizes match; needs model.lookahead_actor_hidden = the blind actor's sizes
  critic_warmup_iterations: 20 # the first 20 iterations train the critic alone: an export or pretrained:NAME carries
                               # no critic, and PPO on a fresh critic's advantages pulls the blind actor away
  export: true
  num_workers: auto
  loggers: [csv, tensorboard]
  env_module: torchloco.envs.make
  log_every: 1
  reward_schedule: []         # [{frames: N, scales: {term: scale}}, ...]: reward scales from N frames on
  collector: local             # local: this process + train.num_workers env processes; ray: remote collectors (docs/cluster.md)
  ray:                         # with collector=ray (torchloco/trainers/ray_collection.py: RayConfig)
    address: local             # local: a Ray instance sized to this machine; auto: the cluster `ray start` joined; HOST:PORT
    num_collectors: auto       # auto: as many as the cluster's CPUs (or GPUs) fit; env.num_envs is split over them
    cpus_per_collector: 1
    gpus_per_collector: 0      # 1: each collector simulates on a GPU of its own
    workers_per_collector: 1   # env processes inside each collector
    collector_device: auto     # auto: cuda:0 with a GPU, else cpu
