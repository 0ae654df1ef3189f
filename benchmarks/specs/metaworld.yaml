# Meta-World button-press (MT1: the button placed anew each episode), PEBBLE (--method pebble:
# SAC, state-entropy pre-training, relabelled replay) from synthetic labels against SAC on the
# true reward at the same steps, 3 seeds, scored by the env's own success test (rlhp evaluate's
# success rate) beside the return.
# The budget is what a 2-core laptop gives in one sitting beside other work: 30k env steps
# (60 episodes of 500 steps; SAC runs ~65 steps/s on a free core) and 500 labels. The papers'
# Meta-World curves run to 1M env steps with thousands to tens of thousands of labels (PEBBLE,
# Lee et al. 2021, Fig. 4): some 30 times the steps of this grid.
# Expected before it ran (2026-12-24): at 30k steps SAC on the true reward presses the button in
# some episodes but not most; PEBBLE spends its first 10k steps on pre-training and random
# actions and has 20k steps of RL on r̂, so it is behind SAC, with overlapping spreads at 3 seeds.
#   rlhp sweep benchmarks/specs/metaworld.yaml --out runs/metaworld --workers 2 --order seed
#   python benchmarks/suites.py runs/metaworld --out benchmarks/results/suites/metaworld.json
name: metaworld
description: Meta-World button-press, PEBBLE with 500 labels vs SAC on the true reward, 30k steps, 3 seeds
envs:
  rlhp/MetaWorld-button-press-v3: {steps: 30000}
labels: [500]
seeds: 3
variants:
  - {name: true-sac, args: {reward: true, algo: sac}}
  - method:pebble
args: {sync: true, eval-every: 10000}
