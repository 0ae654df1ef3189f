# Issue 13's robustness on Swimmer: what rescues the seed that swimmer5.yaml's 700-label run
# loses (seed 2: 101 against 341 on the true reward)? Its final r̂ is not the cause: held fixed
# from the first step it trains the same agent to 280 (benchmarks/frozen_reward.py), while the
# first r̂ (199 labels on the random policy's clips) trains it to ~30 and the one at 312 labels
# to ~100, the slow gait the run settles in. So these variants change what the early r̂ pays for,
# screened on seed 2 first, then the best at the 5 seeds. Same --out as swimmer5.yaml, so its
# true-reward cells are the baseline.
# Not a grid to run whole: the cells run (2026-12-17, docs/results.md) were
#   rlhp sweep benchmarks/specs/swimmer-rescue.yaml --out runs/swimmer5 --workers 2 --seeds 2 --labels 700
#   rlhp sweep benchmarks/specs/swimmer-rescue.yaml --out runs/swimmer5 --workers 2 --only rank4 --labels 350,700
#   rlhp sweep benchmarks/specs/swimmer-rescue.yaml --out runs/swimmer5 --workers 2 --only init350 --labels 700
#   rlhp sweep benchmarks/specs/swimmer-rescue.yaml --out runs/swimmer5 --only full --labels 1400 --seeds 2,4
# (rounds1k was stopped at 25k steps). 7-12 min a learned cell, two to four jobs at a time.
name: swimmer-rescue
description: Swimmer-v5, 300k steps, 700 labels, variants of what the early reward model sees, against the true reward, 5 seeds
envs:
  Swimmer-v5: {steps: 300000, args: {initial-labels: 25%}}   # the paper's, as when run (the preset has 50% since 2026-12-18)
labels: [350, 700, 1400]   # 350: rank4 only (its 1,400 clips = 700 pairs'); 1400: full only (2,800 clips = 700 rankings')
seeds: 5
variants:
  - true
  - full                                             # the paper's method: pairs
  - {name: obs, args: {reward-inputs: obs}}          # r̂ of the state alone, no action
  - {name: rank4, args: {clips-per-query: 4}}        # four clips ranked per query
  - {name: uniform, args: {schedule: uniform}}       # labels spread evenly over the run
  - {name: init350, args: {initial-labels: 350}}     # half the budget on the random policy's clips (default 25%)
  - {name: rounds1k, args: {round-every: 1000}}      # refit r̂ every 1,000 steps (default 3,000)
args: {sync: true, eval-every: 25000}
