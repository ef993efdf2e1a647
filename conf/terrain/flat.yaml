# TerrainConfig (torchloco/sim/config.py)
mix: {flat: 1.0}
