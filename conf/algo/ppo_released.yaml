# PPO as in the authors' released (CPU RaiSim) trainer. See torchloco/objectives/ppo.py:PPOConfig.
name: ppo_released
num_envs: 200           # the stage config passes this to env.num_envs
steps_per_env: 600      # frames per iteration = num_envs * steps_per_env = 120k
epochs: 4
minibatches: 4          # 30k frames per minibatch
clip_epsilon: 0.2
gamma: 0.997
lmbda: 0.95
critic_coeff: 0.5
entropy_coeff: 0.0
loss_critic_type: l2
clip_value: true        # clipped value loss (clip = clip_epsilon)
normalize_advantage: batch
lr: 5.0e-4              # Adam
lr_schedule: constant   # constant | linear | adaptive
min_lr: 1.0e-5
max_lr: 1.0e-2
desired_kl: 0.01        # only for lr_schedule=adaptive
max_grad_norm: 0.5
imitation:              # released: 0.3 * RL + 0.7 * MSE on fractal and up-stairs envs
  enabled: false
  rl_weight: 0.3
  imitation_weight: 0.7
  mask_key: [priv, imitation_mask]
  reference_key: [imitation, reference_loc]
  reference: null       # a checkpoint of the reference policy; flat_phase, start or init_from (torchloco/trainers/imitation_reference.py)
  release_key: null     # e.g. [priv, h_ahead]: samples where that input is non-zero are free of the term
