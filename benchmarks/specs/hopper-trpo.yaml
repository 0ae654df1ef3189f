# Issue 13's robustness goal on Hopper with the paper's own algorithm. PPO with the zoo's Hopper
# values stands on the fixed-horizon Hopper (no termination), or stands and then lies down, on
# the true reward itself (hopper-long.yaml at 500k steps: 988 / 186 / 146). TRPO with the zoo's
# values hops there (true reward 2,032 and 2,473 at 300k steps, seeds 0 and 1, 2026-12-17), so
# here the paper's method with TRPO, 700 labels, the 5 seeds of robustness5.yaml.
#   rlhp sweep benchmarks/specs/hopper-trpo.yaml --out runs/hopper-trpo --workers 2 --order seed
#   rlhp report runs/hopper-trpo --goal 0.9 --out docs/img/hopper-trpo
# Measured on the 2-core machine, two cells at a time beside a third job (2026-12-17): 6-9 min a
# true-reward cell (363 steps/s), 9-20 min a learned one (186 steps/s).
name: hopper-trpo
description: Hopper-v5, 150k steps, the paper's method with TRPO at 700 labels against TRPO on the true reward, 5 seeds
envs:
  Hopper-v5: {steps: 150000}
labels: [700]
seeds: 5
variants:
  - {name: true-trpo, args: {reward: true, algo: trpo}}
  - {name: trpo, args: {algo: trpo}}
  # half the labels on the random policy's clips, which held every seed on HalfCheetah and
  # Swimmer (rankings5.yaml, swimmer-rescue.yaml)
  - {name: trpo-init350, args: {algo: trpo, initial-labels: 350}}
args: {sync: true, eval-every: 25000}
