# Fractal ground: 12 x 12 m, 200 x 200 samples, 2 octaves, 0.22 m peak to peak (the method page).
mix: {rough: 1.0}
rough_size: 12.0
rough_samples: 200
rough_octaves: 2
rough_z_scale: 0.22
