# LocomotionEnv (torchloco/envs/config.py: EnvConfig). Every field can be overridden: env.num_envs=256.
defaults:
  - /terrain@terrain: flat
  - /robot@_here_: a1
  - _self_

num_envs: 64
device: ${device}          # "auto": CUDA if present, else CPU
seed: ${seed}
physics_dt: 0.005          # [s]; the paper's 0.0025 x 4 substeps: env.physics_dt=0.0025 env.substeps=4
substeps: 2                # 100 Hz control
episode_length: 1200       # control steps
rewards: released          # released | paper
reward_scales: {}          # per-term overrides: +env.reward_scales.survival=0 (the "+" adds a key)
reward_total_scale: 0.01   # the released code divides the total by 100
commands: {}               # CommandConfig fields (released ranges by default)
terminations: {}
curriculum:
  enabled: false
  mode: frames               # frames: levels follow collected steps; performance: a level per world, by distance walked
  flat_steps: 20000000
  level_steps: 5000000       # frames mode only
  promote_distance: 2.5      # performance mode [m]: walked this far in an episode -> next level
  demote_fraction: 0.5       # performance mode: covered < this share of the commanded distance -> level down
  init_max_level: 0          # performance mode: first stairs level drawn from 0..this per world
randomization:
  enabled: true
randomize_every: 50
action_scale: 0.45         # [rad] per unit action, one number or (hip, thigh, calf); stairs: [0.45, 0.8, 0.8] (docs/blind.md#what-an-action-means)
action_clip: 1.0
action_delay: 2            # control steps (released)
push_force: [400.0, 900.0] # [N], slow commands only
push_every: 300
imitation_kinds: [rough, stairs_up]  # where algo.imitation's term applies (released); [flat] with algo.imitation.reference=flat_phase
lookahead: 0.15            # [m] for h_{t+dt}
lookahead_sweep: []
proprio_history: 0         # [steps] keys.PROPRIO_HISTORY for g_0 (the adaptation stage sets 50); 0: off
terrain_dead_band: 0.08    # [m]
camera: null               # e.g. {width: 64, height: 48} (CameraConfig)
camera_rate: 15.0          # [Hz]
contact_sensors: true
cuda_graph: true  # GPU only: the per-step observation pass replayed as one CUDA graph
