# Issue 13's robustness goal with rankings: does the variant that rescued Swimmer's lost seed
# (swimmer-rescue.yaml: four clips ranked per query) also hold HalfCheetah's seeds? The task
# and budget of robustness5.yaml (150k steps, 700 labels, 5 seeds), whose cells were not kept,
# so the true-reward baseline runs again here (at today's code it does not give robustness5's
# numbers, measured at 2026-12-14/15 commits: seed 0 4,560 against 4,528, seed 1 1,305 against 958).
#   rlhp sweep benchmarks/specs/rankings5.yaml --out runs/rankings5 --workers 2 --order seed
#   rlhp report runs/rankings5 --goal 0.9 --out docs/img/rankings5
name: rankings5
description: HalfCheetah-v5, 150k steps, 700 rankings of 4 clips, or 700 pairs with half on the random policy's clips, against the true reward, 5 seeds
envs:
  HalfCheetah-v5: {steps: 150000}
labels: [700]
seeds: 5
variants:
  - true
  - {name: rank4, args: {clips-per-query: 4, initial-labels: 25%}}   # as when run (the preset has 50% since 2026-12-20)
  # what rescued Swimmer at the paper's budget (swimmer-rescue.yaml): half the labels on the
  # random policy's clips (default 25%)
  - {name: init350, args: {initial-labels: 350}}
  # The paper's method (the preset's 25%) at the code of the two above; robustness5.yaml's
  # `full` ran at the 2026-12-15 code, whose true-reward runs these do not reproduce.
  #   rlhp sweep benchmarks/specs/rankings5.yaml --out runs/rankings5 --only full --labels 700 --workers 2 --order seed
  # and at the smaller budgets beside `half`, 3 seeds (which share should HalfCheetah's preset take?):
  #   rlhp sweep benchmarks/specs/rankings5.yaml --out runs/rankings5 --only full,half --labels 100,200,350 --seeds 0,1,2 --workers 2 --order seed
  - {name: full, labels: [100, 200, 350, 700], args: {initial-labels: 25%}}   # the paper's (the preset has 50% since 2026-12-20)
  # Half of each budget on the random policy's clips at the smaller budgets (hopper-trpo-budgets'
  # trpo-half on HalfCheetah): would a 50% preset keep HalfCheetah's 0.9 at 200 labels?
  #   rlhp sweep benchmarks/specs/rankings5.yaml --out runs/rankings5 --only half --labels 200 --seeds 0,1,2 --workers 2
  - {name: half, labels: [100, 200, 350], args: {initial-labels: 50%}}
args: {sync: true, eval-every: 25000}
