# A cut-down Fig. 2 that runs on a laptop: 3 cheap MuJoCo tasks, RL from 700 synthetic labels
# against RL on the true reward, 3 seeds: 3 × 2 × 3 = 18 cells, one cell per core.
# Estimate, from one 50k-step pilot run per task and reward on a 2-core machine shared with other
# work (2026-12-13, load ~4; docs/results.md):
#   true reward:     Swimmer 1,640 env steps/s, HalfCheetah 324, Hopper 308
#   learned reward:  +166 s (Swimmer) and +193 s (HalfCheetah) per 50k steps with 700 labels.
# If that extra is a fixed reward-fitting cost, the grid takes ~1.7 h at the pilot's speed; if it
# grows with the steps (~3.5 ms/step), ~2.6 h. An idle machine is faster than the pilot's.
# Measured (2026-12-14, docs/results.md): 121 min of cell time, about 1 h two cells at a time.
#   rlhp sweep benchmarks/specs/laptop.yaml --out runs/laptop && rlhp report runs/laptop
name: laptop
description: 3 cheap MuJoCo tasks, 700 labels vs true reward, 3 seeds; ~1 h on 2 cores
envs:
  Swimmer-v5: {steps: 300000, args: {initial-labels: 25%}}   # the paper's, as when run (the preset has 50% since 2026-12-18)
  HalfCheetah-v5: {steps: 250000, args: {initial-labels: 25%}}   # the paper's, as when run (the preset has 50% since 2026-12-20)
  # PPO, as when these cells were run and reported: Hopper's preset trains with TRPO since
  # 2026-12-17 (hopper-trpo.yaml).
  Hopper-v5: {steps: 250000, args: {algo: ppo}}
labels: [700]
seeds: 3
variants: [true, full]
args: {sync: true, eval-every: 25000}
