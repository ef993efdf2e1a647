# @package _global_
# Stage 1: PPO trains pi_blind(x_t, z_t, gamma_t) with mu and delta, end to end (torchloco/trainers/ppo.py).
defaults:
  - /model: released
  - /algo: ppo_released
  - /env: default
  - _self_

stage: blind

env:
  num_envs: ${algo.num_envs}   # the algo preset's env count

train:
  max_frames: 1500000000       # 1.5 B frames (curriculum: 500 M flat, then stairs)
  max_minutes: null            # wall-clock budget of this run [min]; null = none
  max_total_minutes: null      # budget over resumed segments [min], first iterations included (checkpoints keep the sum)
  checkpoint_every: 50         # iterations
  keep_last: 5
  resume: null                 # PATH to a checkpoint of this stage
  init_from: null
  export: true                 # TorchScript policy in <run_dir>/export/policy.pt
  num_workers: auto            # CPU: os.cpu_count() env workers; CUDA: 1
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
