# The Table I sweep (torchloco/eval/table1.py: Table1Config): lookahead policies at several distances,
# trained with equal budgets (the train: node) from one blind policy, evaluated on the same test terrains.
defaults:
  - /terrain@terrains.stairs: stairs    # test terrains by name (conf/terrain); tests.NAME restricts each
  - /terrain@terrains.mixed: mixed
  - /terrain@terrains.flat: flat
  - _self_

distances: [0.05, 0.15, 0.25, 0.35]   # [m] env.lookahead of each lookahead row (>= 0.05)
blind: ${train.init_from}             # the 0 cm row, and the start of every lookahead run
blind_row: true                       # evaluate the blind policy as the 0 cm row
train_seeds: [0]                      # one lookahead run per distance and seed, equal budgets (train.max_frames, train.max_total_minutes)
eval_seeds: [0, 1, 2]                 # every policy on every test terrain with each of these seeds
episodes: 100                         # finished episodes per evaluation
num_envs: null                        # robots at once in an evaluation; null: min(episodes, 128)
tests:                                # eval restrictions per test terrain (torchloco/eval/run.py EvalConfig fields)
  # the paper's columns under the released evaluation's fall rules (|pitch| <= 0.8 rad, trunk >= 0.10 m on every
  # terrain: torchloco/eval/config.py RELEASED_EVAL_TERMINATIONS); flat ground under the training rules
  stairs: {kinds: [stairs_up, stairs_down], stair_height: [0.10, 0.17], terminations: released}
  mixed: {terminations: released}
  flat: {command: [0.45, 0.0], paper: false}   # does every policy still walk; the paper has no such column
out_dir: runs/table1                  # train/<row>_seed<k>/ (checkpoints), eval/*.json, table1.{json,md,png}; reused when called again
evaluate: true                        # false: train only (a GPU slice), evaluate at a later call on any machine
figure: true                          # table1.png (needs matplotlib: pip install -e ".[figures]")
