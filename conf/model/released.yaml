# Networks as in the authors' released code (see torchloco/modules/factory.py:ModelConfig).
name: released
proprio_dim: 42         # keys.PROPRIO
extrinsics_dim: 23      # keys.EXTRINSICS (e_t)
terrain_dim: 2          # keys.TERRAIN_NOW / TERRAIN_AHEAD (h_t, h_{t+dt}) [m]
action_dim: 12
z_dim: 8                # mu: 23 -> 256 -> 128 -> 8
gamma_dim: 1            # delta: 2 -> 64 -> 16 -> 1, shared by h_t and h_{t+dt}
activation: leaky_relu
mu_hidden: [256, 128]
mu_ignores: []          # parts of e_t (keys.EXTRINSICS_PARTS) mu reads at their running mean; the critic reads all of e_t
delta_hidden: [64, 16]
actor_hidden: [128, 128]
lookahead_actor_hidden: [128, 128]
critic_hidden: [128, 128]
critic_inputs: [proprio, extrinsics, h_t, h_ahead]   # privileged critic
init_std: 0.3           # initial action std, per unit action at std_reference_scale
min_std: 0.2            # std floor, same units
std_reference_scale: 0.45  # [rad] joints with another env.action_scale get std x 0.45 / scale (noise in radians kept)
tanh_mean: true
obs_clip: 10.0          # normalised observations clipped to +-10
normalize_privileged: true
