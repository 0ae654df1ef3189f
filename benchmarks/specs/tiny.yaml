# A smoke test of the whole pipeline in a few minutes on 2 cores: does `rlhp sweep` + `rlhp report`
# work end to end here? The numbers say nothing about learning.
name: tiny
envs:
  InvertedPendulum-v5: {steps: 4000}
labels: [40]
seeds: [0]
variants: [true, full]
args: {sync: true, eval-every: 1000}
