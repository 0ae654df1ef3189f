# Dict-observation suites on a laptop: MiniGrid-DoorKey-5x5 (PPO, a symbolic view + direction)
# and FetchReach (PPO, the Fetch arm's Dict of observation / achieved_goal / desired_goal), RL
# from synthetic labels against RL on the true reward at the same steps, 3 seeds.
# Expected before it ran (2026-12-24): the true-reward DoorKey pilot (200k steps, seed 0, no
# entropy bonus, deterministic evaluations) began
# to reach the goal at ~125k steps (training episodes 0.5 at 155k), so at 150k the true
# baseline is still climbing and the learned run, judged on visible progress (key, door, goal),
# may be level with it or ahead; FetchReach's true pilot was at -1.2 (random -10) by 22k steps,
# so at 50k both should be near the task's best (a ratio of returns that are negative reads
# as true ÷ learned: rlhp report's normalisation by the random policy is used instead).
#   rlhp sweep benchmarks/specs/suites.yaml --out runs/suites --workers 2 && rlhp report runs/suites
name: suites
description: MiniGrid-DoorKey-5x5 and FetchReach, labels vs true reward, 3 seeds
envs:
  MiniGrid-DoorKey-5x5-v0: {steps: 150000, args: {eval-every: 25000}}
  FetchReachDense-v4: {steps: 50000, args: {eval-every: 10000, teacher: "python:rlhp.feedback.goals:fetch_reach"}}
labels: [300]
seeds: 3
variants: [true, full]
args: {sync: true}
