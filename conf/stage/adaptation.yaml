# @package _global_
# Stage 3: the adaptation module g_0 (RMA phase 2), trained on-policy with DAgger against a frozen
# blind or lookahead policy (torchloco/trainers/adaptation.py). The result is a policy that reads
# proprio and the proprio history only.
#   python recipes/train.py +stage=adaptation train.init_from=pretrained:blind_stairs
#   python recipes/train.py +experiment=adaptation_blind_stairs     # the published result
defaults:
  - /model: released        # only used when a checkpoint carries no model config
  - /env: default
  - _self_

stage: adaptation

env:
  num_envs: 1024
  proprio_history: ${adaptation.model.history}

adaptation:
  model:
    history: 50             # [control steps] of keys.PROPRIO_HISTORY (released 50; at least 40)
    embed_dim: 32           # per-step embedding and Conv1d channels (released)
    activation: leaky_relu
    align_newest: false     # true: the strided windows end at the newest observation (released: they skip the 2 newest of 50)
  steps_per_env: 24         # control steps per robot per iteration
  epochs: 1                 # released: one pass of four minibatches per iteration
  minibatches: 4
  lr: 5.0e-3                # Adam (released)
  lr_step: 200              # [iterations] StepLR step (released)
  lr_gamma: 0.1
  teacher_share: [1.0, 0.0] # share of robots acting on the teacher's latents: start, end
  teacher_share_frames: 0.2 # ... moving linearly over this fraction of train.max_frames; then g_0 drives alone
  heldout_steps: 600        # [control steps] of the held-out rollout at the end (other seeds); 0: none
  latent_loss: 1.0          # weight of MSE(z) + MSE(gamma_t) (released: the only term)
  action_loss: 0.0          # weight of MSE(head(g_0's latents), head(teacher's latents)) on the mean actions; 0: off
  readout_loss: 0.0         # weight of the error in z along a linear readout of z to readout_parts of e_t (refit on each batch); 0: off
  readout_parts: [yaw_rate] # keys.EXTRINSICS_PARTS names or vx / vy / yaw_rate
  train_head: false         # also train a copy of the teacher's head on the action term (behaviour cloning); false: released
  head_lr: 1.0e-4           # Adam rate of that copy (same StepLR)
  init_g0_from: null        # g_0 starts from this g_0 (adaptation checkpoint, export, pretrained:NAME) when the
                            # teacher kept its encoders (docs/adaptation.md); null: at random, as released

train:
  init_from: null           # required: blind / lookahead checkpoint, its export, or pretrained:NAME
  max_frames: 30000000
  max_minutes: null
  checkpoint_every: 50      # iterations
  keep_last: 3
  resume: null              # an adaptation checkpoint (it carries its teacher)
  export: true              # <run_dir>/export/policy.pt: the deployable policy
  num_workers: auto
  loggers: [csv, tensorboard]
  env_module: torchloco.envs.make
  log_every: 1
