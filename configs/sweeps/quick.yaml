# The main job (`make run`): a small but complete experiment on a 2-core laptop in well under
# 15 minutes. Two objects (the two planning tasks' objects), both models, both strategies,
# the paper's five seeds and schedule (10 initial pushes + 9 rounds of 10 -> 100), from a pool
# of 1,000 instead of 9,000 and 500 epochs instead of 1,000; both tasks planned with both
# samplers at three data sizes and executed open loop in MuJoCo. Scale up with --set or use
# paper.yaml.
name: quick
description: small but complete ActivePusher experiment (laptop, ~15 min)
objects: [cracker_box, mustard_bottle]
data:
  n_pool: 1000
  n_test: 200
  spare: 0.1
  seed: 0
learning:
  models: [mlp, residual]
  strategies: [random, bait]
  seeds: [0, 1, 2, 3, 4]
  initial: 10
  rounds: 9
  batch: 10
  labels: pool
  training:
    epochs: 500
planning:
  enabled: true
  tasks: [push_to_region, push_to_edge]
  samplers: [uniform, active]
  models: [mlp-random, residual-bait]
  data_sizes: [10, 50, 100]
  problems: 10
  repetitions: 1
  closed_loop: false
  planner:
    time_limit: 1.0
    batch_size: 2000
