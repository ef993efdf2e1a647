# Stairs up and down (the released code sends 75% of stair episodes downstairs, risers capped at 0.17 m).
mix: {flat: 0.1, stairs_up: 0.25, stairs_down: 0.65}
step_height: [0.10, 0.23]
step_lengths: [0.30, 0.40, 0.50, 0.60]
num_steps: 8
chamfer: 0.025
chamfer_fraction: 0.5
