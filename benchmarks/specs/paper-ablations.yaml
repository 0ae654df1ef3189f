# The paper's ablations (Fig. 5, §3.3) at 700 labels, with the full method and the true-reward
# baseline as reference lines: 8 tasks × 8 variants × 5 seeds = 320 cells; for a cluster. Same
# tasks and step budgets as paper-mujoco.yaml, so both can share one --out (shared cells run once):
#   rlhp sweep benchmarks/specs/paper-ablations.yaml --out /shared/runs/paper --ray auto
name: paper-ablations
envs:
  HalfCheetah-v5: {steps: 1000000, args: {initial-labels: 25%}}   # the paper's (the preset has 50%)
  Hopper-v5: {steps: 1000000}
  Walker2d-v5: {steps: 1000000}
  Swimmer-v5: {steps: 1000000, args: {initial-labels: 25%}}   # the paper's (the preset has 50%)
  Ant-v5: {steps: 1000000}
  Reacher-v5: {steps: 300000}
  InvertedPendulum-v5: {steps: 100000, args: {eval-every: 10000}}
  InvertedDoublePendulum-v5: {steps: 300000}
labels: [700]
seeds: 5
variants:
  - true
  - full
  - random-queries
  - no-ensemble
  - no-online-queries
  - no-regularization
  - segment-length-1
  - target
args: {sync: true, eval-every: 50000}
