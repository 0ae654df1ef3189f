# Issue 13: which of PEBBLE's settings matter with SAC on HalfCheetah, one taken back at a time.
# `--method pebble` differs from SAC with the paper's settings (`algo: sac`) in five things:
# 50-step segments (the paper's 1.5 s is 30 steps here), r̂ 3×128 with a tanh output,
# state-entropy pre-training with the critic reset after, relabelling, and feedback in equal
# rounds. The two that bear on per-step credit are taken back here: the segment length (25,
# half of PEBBLE's) and the tanh output (linear, the paper's). The shorter segments, which
# turned out to matter, also get the budget curve. SAC's own true-reward baseline is
# fewer-labels.yaml's `true-sac` (same name, steps and args: one --out, run once).
#   rlhp sweep benchmarks/specs/pebble-settings.yaml --out runs/ablations --workers 2 --order seed
#   rlhp report runs/ablations/HalfCheetah-v5/true-sac-s* runs/ablations/HalfCheetah-v5/labels*-{sac-paper,method-pebble,pebble-*}-s* --out docs/img/pebble-settings
# A cell takes 40 min on a core of the 2-core machine (65 SAC steps/s), 70 min on a busy one.
name: pebble-settings
description: PEBBLE's settings one at a time against SAC with the paper's, HalfCheetah, 3 seeds
envs:
  HalfCheetah-v5: {steps: 150000}
labels: [200]
seeds: 3
variants:
  - {name: true-sac, args: {reward: true, algo: sac}}
  - {name: sac-paper, args: {algo: sac, initial-labels: 25%}}   # the paper's (the preset has 50% since 2026-12-20)
  - method:pebble
  - {name: pebble-linear, args: {method: pebble, reward-output: linear}}
  - {name: pebble-seg25, args: {method: pebble, segment-steps: 25}, labels: [100, 200, 350, 700]}
args: {sync: true, eval-every: 25000}
