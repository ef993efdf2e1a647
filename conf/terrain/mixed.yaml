# Everything the method trains on: flat, stairs, inclines and fractal ground.
mix: {flat: 0.1, stairs_up: 0.25, stairs_down: 0.35, incline_up: 0.05, incline_down: 0.05, rough: 0.2}
step_height: [0.10, 0.23]
num_steps: 8
chamfer: 0.025
