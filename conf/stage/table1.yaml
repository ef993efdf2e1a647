# @package _global_
# Table I of the paper as one recipe: lookahead policies for d in table1.distances trained from the
# blind policy (train.init_from) with equal budgets, the blind policy as the 0 cm row, every policy
# evaluated on the same test terrains (torchloco/eval/table1.py). Training and evaluations already done
# in table1.out_dir are reused, and unfinished runs resume from their last checkpoint.
#   python recipes/table1.py train.init_from=runs/blind/<date>/checkpoints/ckpt_<frames>.pt
#   python recipes/table1.py +experiment=table1          # the paper's setting on one GPU
defaults:
  - lookahead               # the training config of every lookahead run (model, algo, env, train)
  - /table1: default
  - _self_

stage: table1
