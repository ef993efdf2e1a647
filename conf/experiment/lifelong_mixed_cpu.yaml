# @package _global_
# The simulated CMS loop on the 2-core CPU with the policies of the paper's terrain (fractal ground, inclines,
# stairs, 10% flat): day 0 walks pretrained:blind_mixed_g0 on the training staircases; each day's g_i drives
# pretrained:lookahead_15cm_g0 (Table I's 15 cm row behind its g_0) on the held-out staircases, beside the day-0
# policy (the baseline), pretrained:lookahead_15cm with the simulator's gamma_{t+dt} (the ceiling), the vision
# policy on the simulator's gamma_{t+dt} (a perfect g_i) and the vision system with an untrained g_i. Collection
# and days are lifelong_stairs_cpu's; every system is evaluated on 100 episodes of each of 3 held-out seeds
# (about 7 minutes a system on 2 cores; the run takes about an hour).
#   python recipes/train.py +experiment=lifelong_mixed_cpu
#   python recipes/train.py +experiment=lifelong_mixed_cpu seed=1   # another seed, in runs/lifelong_mixed_cpu/seed_1
# The two g_0s estimate gamma_t in one latent space: lookahead_15cm kept blind_mixed's delta frozen.
defaults:
  - lifelong_stairs_cpu
  - _self_

run_dir: runs/lifelong_mixed_cpu/seed_${seed}
lifelong:
  policy: pretrained:blind_mixed_g0
  vision_policy: pretrained:lookahead_15cm_g0
  ceiling: pretrained:lookahead_15cm
  perfect_vision: true
  heldout:
    seed: [1000, 1001, 1002]
    episodes: 100
    num_envs: 100           # two env workers of 50
