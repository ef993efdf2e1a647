# Network sizes as printed in the paper: pi_blind [128, 128], pi (lookahead) [256, 128].
defaults:
  - released
  - _self_

name: paper
actor_hidden: [128, 128]
lookahead_actor_hidden: [256, 128]
