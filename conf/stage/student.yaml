# @package _global_
# Stage 3b: PPO goes on training the head of a deployable policy (g_0 behind its teacher's head) on its own
# reward, g_0 frozen (torchloco/trainers/student_start.py). DAgger fits g_0 to the teacher's latents; here the
# head learns to act on g_0's estimates, which lag where proprioception cannot know (a riser not yet touched).
#   python recipes/train.py +stage=student train.init_from=pretrained:blind_stairs_g0 env.action_scale=[0.45,0.8,0.8]
#   python recipes/train.py +experiment=student_blind_stairs_cpu       # the stairs recipe on a 2-core CPU
# The networks are the start's (model.* is not read); the critic reads privileged state and starts fresh
# when the start is an export.
defaults:
  - /model: released
  - /algo: ppo_gpu
  - /env: default
  - _self_

stage: student

# A fine-tune, as the lookahead stage: half the blind recipe's steps (desired KL 0.005, a floor low enough
# for the schedule to hold it), anchored to where it starts (the imitation term towards a frozen copy of the
# start's head, on every sample). Without the anchor the stairs student learns to stand still on its own
# reward (3 M frames on the CPU: 0.08 m/s for a 0.44 m/s command, stairs 59% -> 27%; docs/adaptation.md).
# 1024 robots, a size that a CPU also runs (a GPU preset sets more).
algo:
  num_envs: 1024
  desired_kl: 0.005
  min_lr: 1.0e-6
  imitation:
    enabled: true
    reference: start
    rl_weight: 1.0
    imitation_weight: 20.0   # x the mean squared difference of the action means, as the lookahead stage

env:
  num_envs: ${algo.num_envs}
  imitation_kinds: [flat, stairs_up, stairs_down, incline_up, incline_down, rough]   # the anchor holds everywhere
  proprio_history: 50          # [control steps] = g_0's history (a start with another one says so)

train:
  max_frames: 100000000
  max_minutes: null
  max_total_minutes: null
  checkpoint_every: 50
  keep_last: 5
  resume: null                 # PATH to a checkpoint of this stage
  init_from: null              # required: an adaptation checkpoint, its export, or pretrained:NAME (e.g. blind_stairs_g0)
  critic_warmup_iterations: 20 # the first 20 iterations train the critic alone: an export carries no critic
  export: true                 # <run_dir>/export/policy.pt: deployable, as its start
  num_workers: auto
  loggers: [csv, tensorboard]
  env_module: torchloco.envs.make
  log_every: 1
  reward_schedule: []
  collector: local
