# Issue 13: does the PEBBLE variant's 350-label Hopper result (5 seeds, every one >= 1.16 of SAC's
# true-reward mean; hopper-pebble5.yaml) hold on the three more seeds that the 700-label runs
# have (hopper-pebble-700x8.yaml)? Same cell name and args, so the two budgets pair by seed.
#   rlhp sweep benchmarks/specs/hopper-pebble-350x8.yaml --out runs/hopper-pebble-350x8 --workers 2
name: hopper-pebble-350x8
description: Hopper-v5, 100k steps, the PEBBLE variant (SAC, 25-step clips) at 350 labels, seeds 5-7
envs:
  Hopper-v5: {steps: 100000}
labels: [350]
seeds: [5, 6, 7]
variants:
  - {name: pebble-seg25, args: {method: pebble, algo: sac, segment-steps: 25}}
args: {sync: true, eval-every: 25000}
