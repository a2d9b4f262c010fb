# The paper's planning experiment at its full budget, for a Ray cluster: both tasks, 100
# problems x 5 repetitions at every data size 10 ... 100, 3 s of anytime SST per problem, under
# both planning protocols (components/planning/protocol.py), paired on the same problems: the
# paper's three curves (residual-BAIT with uniform and with active sampling, MLP-random with
# uniform) open loop, and the authors' two closed-loop configurations (MLP-random / uniform,
# residual-BAIT / active) at every size under both closed loops (ours: replan after every push
# within 1 s, 10 pushes at most; theirs: the whole plan, then one 3 s replan). Repetitions are
# each protocol's own: ours plans repetition r with learning seed r's model on problem set r,
# the authors' every repetition with the seed-0 model on the same starts, only SST's seed varying
# (`--set planning.planner.repetition_seeds=independent` plans theirs with every seed's model too).
# Learning: what planning needs at the paper's protocol (the two task objects, pool 9,000 + test
# 1,000, MLP-random and residual-BAIT, 5 seeds, 10 + 9 x 10 pushes, 1,000 epochs, raw encoding).
#
# Cost: `activepusher sweep paper-planning --dry-run` prints the core-hours and the wall time on
# N cores from the seconds per problem measured in orchestration/sweep/summary.py. Do not run
# it on a laptop; on a cluster (README, "Running on a Ray cluster"):
#   activepusher sweep paper-planning --address auto --tracking-uri http://HEAD:5000
name: paper-planning
description: the paper's planning experiment at full budget (100 problems x 5 repetitions, sizes 10-100, both protocols), for a cluster
objects: [cracker_box, mustard_bottle]
data:
  n_pool: 9000
  n_test: 1000
  spare: 0.05
  seed: 0
learning:
  models: [mlp, residual]
  strategies: [random, bait]
  methods: [mlp-random, residual-bait]
  seeds: [0, 1, 2, 3, 4]
  initial: 10
  rounds: 9
  batch: 10
  labels: pool
  physics_baseline: false
  training:
    epochs: 1000
  model:
    encoding: raw      # the authors' input (side/4, offset, distance, + raw physics for residual)
planning:
  enabled: true
  protocol: both
  tasks: [push_to_region, push_to_edge]
  samplers: [uniform, active]
  models: [mlp-random, residual-bait]
  combinations: [residual-bait/uniform, residual-bait/active, mlp-random/uniform]
  data_sizes: [10, 20, 30, 40, 50, 60, 70, 80, 90, 100]
  problems: 100
  repetitions: 5
  closed_loop: false
  closed_loop_data_sizes: [10, 20, 30, 40, 50, 60, 70, 80, 90, 100]
  closed_loop_combinations: [mlp-random/uniform, residual-bait/active]
  planner:
    mode: anytime
    time_limit: 3.0
