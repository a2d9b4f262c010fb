# The measured reproduction of the paper on one quiet 2-core machine in about an hour
# (`activepusher sweep reproduce`, then `activepusher report reproduce`).
#
# The paper's learning protocol in full: 4 objects, pool 9,000 + test 1,000 pushes,
# mlp / residual x random / BAIT, 5 seeds, 10 initial + 9 rounds of 10, 1,000 epochs, the
# authors' raw input encoding. Both planning tasks with 100 problems per point at 10 / 50 / 100
# pushes, uniform vs active sampling, MLP-random and residual-BAIT, open loop; plus closed loop
# for both tasks at 100 pushes.
#
# Documented overrides against `paper` to fit the hour (estimate below):
#   - planning.repetitions 1 (paper: 5): each point is 100 problems once, not 5 x 100
#     (--set planning.repetitions=2 adds ~25 min);
#   - planner.mode first, time_limit 1.5 s (paper: 3 s of anytime refinement): anytime spends the
#     whole budget on every problem, first stops at the first exact plan. The authors' tight
#     region target is often not met this fast (measured: 40 % of region problems solved at 1 s,
#     2026-12-14): the report counts those as plan failures, apart from execution failures;
#   - plan-failure protocol 'bounded' (the default; the authors re-solved until exact:
#     --set planning.planner.plan_failures=resolve reports that protocol under its name).
#
# Estimate for a quiet 2-core machine from per-unit costs (README "Measured figures" and
# 2026-12-14 measurements under load 3-8, which were 1.5-3x slower):
#   collection  42,000 pushes at ~61 pushes/s per core (bench sim)                 ~   700 core-s
#   learning    80 cells: 10 fits of 1,000 epochs (1.5 s at 100 pushes, bench train:
#               ~9 s a cell) + 9 BAIT selections from 9,000 (~1 s each, bench bait)
#               in the 40 BAIT cells                                                ~ 1,100 core-s
#               (measured under load at pool 2,000: 62 s a cell, fit + selection)
#   open loop   2,400 problems x (~1.0 s SST: measured 0.46-0.79 s mean at 1 s,
#               failures use the whole 1.5 s; + ~6 pushes executed)                 ~ 2,700 core-s
#   closed loop 800 problems x (~1.4 s planning with replans, measured; + ~9 pushes) ~ 1,250 core-s
#   total ~5,750 core-s = ~48 min on 2 cores, plus start-up, the physics baselines and logging:
#   about 55 min.
name: reproduce
description: the paper's learning protocol in full and both planning tasks, one quiet 2-core machine in ~1 h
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
  data_sizes: [10, 50, 100]
  problems: 100
  repetitions: 1
  closed_loop: false
  closed_loop_data_sizes: [100]
  planner:
    mode: first
    time_limit: 1.5
    replan_time: 1.0
