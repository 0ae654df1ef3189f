# The paper's ablation figure (Fig. 5, §3.3) cut to a laptop: one task, the six ablations beside
# the full method and the true-reward baseline, 3 seeds, 700 labels: 8 variants × 3 seeds = 24 cells.
# HalfCheetah-v5 at 150k steps: ~5 min a cell on 2 cores, ~1.2 h two cells at a time.
#   rlhp sweep benchmarks/specs/laptop-ablations.yaml --out runs/ablations --workers 2
#   rlhp report runs/ablations --out docs/img/ablations
name: laptop-ablations
description: HalfCheetah-v5, 150k steps, 700 labels, the six ablations of Fig. 5, 3 seeds
envs:
  HalfCheetah-v5: {steps: 150000, args: {initial-labels: 25%}}   # the paper's, as when run (the preset has 50% since 2026-12-20)
labels: [700]
seeds: 3
variants:
  - true
  - full
  - random-queries
  - no-ensemble
  - no-online-queries
  - no-regularization
  - segment-length-1
  - target
args: {sync: true, eval-every: 25000}
