# Which kept checkpoint a PPO run exports (torchloco/eval/select.py): its newest `last` checkpoints are
# evaluated on these tests with one seed, and of those that reach the blind goal's flat line at every
# screened speed (success >= `line`, tracking error < `vx_error_line`) the one that climbs the most
# stairs is exported (none reaches it: the best flat-ground success). The run's summary names it (export_selected) and <run_dir>/select.json holds the screen.
# The goal's evaluations (benchmarks/blind_goal.py) use seeds 0-4: the screen's seed is not among them.
# Add it to a preset with `- /select: goal` in its defaults.
defaults:
  - /terrain@terrains.stairs: stairs
  - /terrain@terrains.flat: flat
  - _self_

last: 6          # checkpoints screened, the final one included
seed: 100        # evaluation seed of the screen
episodes: 100    # finished episodes per evaluation
num_envs: null   # robots at once; null: min(episodes, 128)
tests:
  stairs: {terrain: stairs, kinds: [stairs_up, stairs_down], stair_height: [0.10, 0.17]}
  flat0.35: {terrain: flat, command: [0.35, 0.0]}
  flat0.55: {terrain: flat, command: [0.55, 0.0]}
floor: [flat0.35, flat0.55]   # 0.55 m/s is where a stairs policy first loses flat ground
line: 0.95            # torchloco.eval.goal FLAT_SUCCESS
vx_error_line: 0.1    # [m/s] torchloco.eval.goal FLAT_VX_ERROR
score: stairs
