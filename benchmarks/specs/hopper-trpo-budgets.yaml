# Issue 13: labels to reach 0.9 of the true-reward baseline on the second laptop task (Hopper-v5),
# with the paper's own algorithm. PPO with the zoo's values never reaches 0.9 on Hopper at 150k
# steps (0.41 at 350 labels, 0.77 at 700: fewer-labels.yaml); TRPO does at 700 labels on seed 0
# (1.42, hopper-trpo.yaml). Budgets 100 / 200 / 350 / 700, 3 seeds. The true-reward cells and
# the 700-label cells are hopper-trpo.yaml's (same steps and args): give both specs the same
# --out and they run once.
#   rlhp sweep benchmarks/specs/hopper-trpo-budgets.yaml --out runs/hopper-trpo --workers 2 --order seed
#   rlhp report runs/hopper-trpo --goal 0.9 --out docs/img/hopper-trpo-budgets
# Measured on the 2-core machine, two cells at a time beside a third job (2026-12-17): 6-9 min a
# true-reward cell, 10-18 min a learned one at 100-350 labels.
name: hopper-trpo-budgets
description: Hopper-v5, 150k steps, the paper's method with TRPO at 100-700 labels against TRPO on the true reward, 3 seeds
envs:
  Hopper-v5: {steps: 150000}
labels: [100, 200, 350, 700]
seeds: 3
variants:
  - {name: true-trpo, args: {reward: true, algo: trpo}}
  - {name: trpo, args: {algo: trpo}}
  # Half of each budget on the random policy's clips (hopper-trpo.yaml's trpo-init350 at 700),
  # which held every seed on HalfCheetah and Swimmer: does it lower the labels needed for 0.9?
  #   rlhp sweep benchmarks/specs/hopper-trpo-budgets.yaml --out runs/hopper-trpo --only trpo-half --workers 2 --order seed
  # Measured 2026-12-18 (IQM, 3 seeds): 0.80 / 0.91 / 0.63 at 100 / 200 / 350 labels, against the
  # default's 0.58 / 0.81 / 0.84: it lifts the small budgets and not the 350 one.
  - {name: trpo-half, labels: [100, 200, 350], args: {algo: trpo, initial-labels: 50%}}
args: {sync: true, eval-every: 25000}
