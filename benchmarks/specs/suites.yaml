# Dict-observation suites on a laptop: MiniGrid-DoorKey-5x5 (PPO, a symbolic view + direction)
# and FetchReach (PPO, the Fetch arm's Dict of observation / achieved_goal / desired_goal), RL
# from synthetic labels against RL on the true reward at the same steps, 3 seeds.
# Expected before it ran (2026-12-24, the third grid: the first two stopped, notes/suites.md):
# on the true reward, PPO with an entropy bonus reached 0.95 by 150k steps on seed 0 and 0.96 by
# 75k on seed 1 (sampled evaluations), so at 100k the baseline is near the task's best. The
# learned runs of the second grid learned to take the key and open the door from the labels,
# then stopped one step from the goal; with the absorbing end now visible to r̂ (an `ended`
# part), they should reach the goal, with a ratio near 0.8 if they do so later than the baseline.
# FetchReach (unchanged since the first grid): the true pilot was at -1.2 (random -11.9) by 22k
# steps; the learned seed 0 of the first grid scored 0.83 at 50k, still climbing.
#   rlhp sweep benchmarks/specs/suites.yaml --out runs/suites --workers 2 && rlhp report runs/suites
name: suites
description: MiniGrid-DoorKey-5x5 and FetchReach, labels vs true reward, 3 seeds
envs:
  MiniGrid-DoorKey-5x5-v0: {steps: 100000, args: {eval-every: 20000}}
  FetchReachDense-v4: {steps: 50000, args: {eval-every: 10000, teacher: "python:rlhp.feedback.goals:fetch_reach"}}
labels: [300]
seeds: 3
variants: [true, full]
args: {sync: true}
