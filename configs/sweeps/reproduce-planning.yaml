# The planning half of the reproduction, powered to decide its claims, on one 2-core machine in
# about 80 minutes (`activepusher sweep reproduce-planning`, then `activepusher report
# reproduce-planning`): the paper's three planning curves — residual-BAIT with uniform and with
# active sampling, MLP-random with uniform — on both tasks at 10 / 50 / 100 labelled pushes,
# under the authors' planning protocol (components/planning/protocol.py), with the models of all
# five learning seeds: repetition r plans with learning seed r's model on problem set r
# (`planner.repetition_seeds: independent`), so a verdict is about the method, not one seed's
# model. Plus closed loop at 100 pushes for residual-BAIT / active on both tasks under both
# protocols (ours: replan after every push within 1 s, 10 pushes at most; the authors': the
# whole plan, then one 3 s replan from a valid pose short of the goal).
#
# Every planning cell writes one row per problem (problems.csv: task, protocol, sampler, model,
# model_seed, data_size, repetition, problem, closed_loop_policy, start_in_goal, success, ...),
# on which uniform and active pair problem by problem.
#
# Power (from docs/reproduction/planning.csv, the 2026-12-17 reproduction: the authors' re-solve
# leaves no open-loop problem unsolved, solved_rate 1.00 in all 24 cells): uniform vs active on
# residual-BAIT pairs 2 tasks x 3 sizes x 5 seeds x 17 problems = 510 problems for success, and
# as many for path length solved by both (>= 400 needed).
#
# Learning: only what planning needs, the paper's protocol for it: the two task objects, pool
# 9,000 + test 1,000 (the `reproduce` datasets, reused when on disk), MLP-random and
# residual-BAIT, 5 seeds, 10 + 9 x 10 pushes, 1,000 epochs, the authors' raw encoding.
#
# Time, from the seconds per problem measured in orchestration/sweep/summary.py
# (`activepusher sweep reproduce-planning --dry-run` prints it): planning ~8,000 worker-seconds
# (open loop 90 cells x 17 problems, closed loop 20 cells x 17), learning ~650 and collecting the
# two datasets ~230 s when missing: ~75-80 minutes on 2 cores.
name: reproduce-planning
description: the paper's planning claims, paired per problem over 5 model seeds, the authors' protocol (and closed loop under both), one 2-core machine in ~80 min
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
  protocol: authors
  tasks: [push_to_region, push_to_edge]
  samplers: [uniform, active]
  models: [mlp-random, residual-bait]
  combinations: [residual-bait/uniform, residual-bait/active, mlp-random/uniform]
  data_sizes: [10, 50, 100]
  problems: 17
  repetitions: 5
  closed_loop: false
  closed_loop_data_sizes: [100]
  closed_loop_protocol: both
  closed_loop_combinations: [residual-bait/active]
  planner:
    mode: anytime
    time_limit: 3.0
    repetition_seeds: independent   # repetition r: learning seed r's model on problem set r
