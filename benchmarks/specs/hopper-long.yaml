# Issue 13's robustness goal on Hopper, at a budget where the true-reward agent hops.
# At 150k steps Hopper's true-reward PPO stands still for the healthy bonus (≈ 1,000 of a
# 1,000-step episode) on four seeds in five, and the learned-reward agents, whose r̂ already
# follows the reward per step at 0.94-0.99, try to hop, fall and are still climbing at the end
# (docs/results.md, "Hopper with shorter clips"). Here the same cells at 500k steps, the paper's
# method at 700 labels, 3 seeds first (robustness5's seeds 3-4 can follow with --seeds).
#   rlhp sweep benchmarks/specs/hopper-long.yaml --out runs/hopper-long --workers 2 --order seed
#   rlhp report runs/hopper-long --goal 0.9 --out docs/img/hopper-long
# On a core of the 2-core machine: ~15 min a true-reward cell, ~40 min a learned one (estimated
# from the 150k-step cells' 560 and 220 steps/s).
name: hopper-long
description: Hopper-v5 at 500k steps, the paper's method at 700 labels against the true reward
envs:
  Hopper-v5: {steps: 500000}
labels: [700]
seeds: 5
variants:
  - true
  - full
args: {sync: true, eval-every: 50000}
