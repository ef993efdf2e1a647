# torchloco's root config. Pick a stage: `python recipes/train.py +stage=blind`.
# Groups: env/, robot/, terrain/, model/, algo/ (PPO stages), stage/ (what to run, `# @package _global_`).
defaults:
  - _self_

seed: 0
# "auto": CUDA if present, else CPU with one worker per core. Or "cpu", "cuda:0".
device: auto
# Where runs write checkpoints, logs and exports (Hydra's run dir by default).
run_dir: ${hydra:runtime.output_dir}

hydra:
  run:
    dir: runs/${oc.select:stage,none}/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
