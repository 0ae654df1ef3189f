# The paper's main ablation finding (§3.3) on the kind of task it was found on: a game from
# pixels, where the states a learning agent reaches (a wall with gaps, the ball above it) are
# not in the random policy's clips. MinAtar Breakout (the paper's Atari wrappers and CNN), 500k
# steps, 1,000 labels, 10 seeds: the full method against the offline reward model (every label
# asked on the random policy's clips before RL) and the true-reward baseline. ~10 min a learned
# cell, ~4 min a true-reward one, two at a time on 2 cores:
#   rlhp sweep benchmarks/specs/ablations-breakout.yaml --out runs/ablations-breakout --workers 2 --order seed
#   rlhp report runs/ablations-breakout --out docs/img/ablations-breakout
# The expected ordering is written down before the grid runs (notes/ablations.md).
name: ablations-breakout
description: MinAtar Breakout, 500k steps, 1,000 labels, full against no online queries, 10 seeds
envs:
  MinAtar/Breakout-v1: {steps: 500000}
labels: [1000]
seeds: 10
variants:
  - true
  - full
  - no-online-queries
args: {sync: true, eval-every: 100000}
