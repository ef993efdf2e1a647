# Large-batch GPU PPO in the legged_gym / rsl_rl style: many envs, short rollouts, adaptive-KL lr.
# gamma / lambda stay the released ones (100 Hz control); the std floor replaces an entropy bonus.
defaults:
  - ppo_released
  - _self_

name: ppo_gpu
num_envs: 4096
steps_per_env: 24       # ~98k frames per iteration
epochs: 5
minibatches: 4
lr: 1.0e-3
lr_schedule: adaptive   # x1.5 / /1.5 when KL leaves [desired_kl / 2, 2 desired_kl], per minibatch
desired_kl: 0.01
critic_coeff: 1.0
max_grad_norm: 1.0
normalize_advantage: minibatch
