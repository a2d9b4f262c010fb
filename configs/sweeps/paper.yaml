# The paper's scale (ICRA 2026, Experiments): 4 objects, pools of 9,000 and test sets of 1,000
# pushes, MLP / residual x random / BAIT, 5 seeds, 10 initial pushes + 9 rounds of 10, training
# 1,000 epochs; both planning tasks with 100 problems x 5 repetitions at several data sizes,
# uniform against active sampling, 3 s per problem, open loop, and closed loop at 100 pushes;
# the authors' raw input encoding. The authors re-solved failed plans until exact: add
# --set planning.planner.plan_failures=resolve for that protocol. Meant for a Ray cluster:
#   activepusher sweep configs/sweeps/paper.yaml --address auto --tracking-uri http://HEAD:5000
name: paper
description: the paper's experiments at full scale
objects: [banana, mug, cracker_box, mustard_bottle]
data:
  n_pool: 9000
  n_test: 1000
  spare: 0.05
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
    epochs: 1000
  model:
    encoding: raw      # the authors' input (side/4, offset, distance, + raw physics for residual)
planning:
  enabled: true
  tasks: [push_to_region, push_to_edge]
  samplers: [uniform, active]
  models: [mlp-random, residual-bait]
  data_sizes: [10, 30, 50, 100]
  problems: 100
  repetitions: 5
  closed_loop: false
  closed_loop_data_sizes: [100]
  planner:
    time_limit: 3.0
