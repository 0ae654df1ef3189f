# Issue 13's robustness goal on Hopper, at a budget where the true-reward agent hops.
# At 150k steps Hopper's true-reward PPO stands still for the healthy bonus (≈ 1,000 of a
# 1,000-step episode) on four seeds in five, and the learned-reward agents, whose r̂ already
# follows the reward per step at 0.94-0.99, try to hop, fall and are still climbing at the end
# (docs/results.md, "Hopper with shorter clips"). Here the same cells at 500k steps, the paper's
# method at 700 labels, 3 seeds first (robustness5's seeds 3-4 can follow with --seeds).
#   rlhp sweep benchmarks/specs/hopper-long.yaml --out runs/hopper-long --workers 2 --order seed
#   rlhp report runs/hopper-long --goal 0.9 --out docs/img/hopper-long
# Measured (2026-12-17, docs/results.md "Hopper at 500k steps"): 30-34 min a true-reward cell,
# 41-60 min a learned one, two or three jobs on the 2-core machine. The premise failed: at 500k
# steps the true-reward agent still stands (seed 0) or stands and then lies down (seeds 1-2).
#   python benchmarks/cross_reward.py RUN_WITH_R_HAT POLICY_RUN...   # is r̂ wrong, or the agent?
name: hopper-long
description: Hopper-v5 at 500k steps, the paper's method at 700 labels against the true reward
envs:
  # PPO, as when these cells were run and reported: Hopper's preset trains with TRPO since
  # 2026-12-17 (hopper-trpo.yaml).
  Hopper-v5: {steps: 500000, args: {algo: ppo}}
labels: [700]
seeds: 5
variants:
  - true
  - full
args: {sync: true, eval-every: 50000}
