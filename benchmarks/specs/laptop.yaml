# A cut-down Fig. 2 that runs on a laptop: 3 cheap MuJoCo tasks, RL from 700 synthetic labels
# against RL on the true reward, 3 seeds: 3 × 2 × 3 = 18 cells, about 2 hours on 2 CPU cores
# (one cell per core). The estimate is from 50k-step runs of each task on a 2-core machine
# (December 2026, shared with other work, load ~4):
#   true reward:     Swimmer 1,640 env steps/s, HalfCheetah 324, Hopper ~300
#   learned reward:  about 0.7-0.8× that, plus ~170 s of reward fitting for 700 labels
# which gives 2 × 7,300 core-seconds; an idle machine is faster. See docs/results.md.
#   rlhp sweep benchmarks/specs/laptop.yaml --out runs/laptop && rlhp report runs/laptop
name: laptop
description: 3 cheap MuJoCo tasks, 700 labels vs true reward, 3 seeds; ~2 h on 2 cores
envs:
  Swimmer-v5: {steps: 500000}
  HalfCheetah-v5: {steps: 250000}
  Hopper-v5: {steps: 250000}
labels: [700]
seeds: 3
variants: [true, full]
args: {sync: true, eval-every: 25000}
