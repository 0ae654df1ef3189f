# Issue 13: is the gain from holding the PEBBLE variant's first fit at 35 labels (700-label
# budget, Hopper) real? At 5 seeds (hopper-pebble5.yaml, hopper-pebble-first35.yaml) the IQM rose
# from 0.74 to 1.01 but seed by seed the change was +297 ± 603 (paired t p = 0.33). Three more
# seeds of both settings, paired by seed, the same cell names and args as those specs.
# 35-46 min a cell, two side by side on the 2-core development machine (2026-12-22). One seed at
# a time, so that each pair finishes together:
#   for s in 5 6 7; do rlhp sweep benchmarks/specs/hopper-pebble-700x8.yaml --out runs/hopper-pebble-700x8 --workers 2 --seeds $s; done
name: hopper-pebble-700x8
description: Hopper-v5, 100k steps, the PEBBLE variant (SAC, 25-step clips) at 700 labels, first fit on 70 (default) or 35 labels, seeds 5-7
envs:
  Hopper-v5: {steps: 100000}
labels: [700]
seeds: [5, 6, 7]
variants:
  - {name: pebble-seg25, args: {method: pebble, algo: sac, segment-steps: 25}}
  - {name: pebble-seg25-first35, args: {method: pebble, algo: sac, segment-steps: 25, initial-labels: 35}}
args: {sync: true, eval-every: 25000}
