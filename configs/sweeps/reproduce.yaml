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
#   - planning.repetitions 1 (paper: 5): each point is 100 problems once, not 5 x 100;
#   - planner.mode first, time_limit 1.0 s (paper: 3 s of anytime refinement): anytime spends the
#     whole budget on every problem, first stops at the first exact plan;
#   - plan-failure protocol 'bounded' (the default; the authors re-solved until exact:
#     --set planning.planner.plan_failures=resolve reports that protocol under its name).
#
# Estimate (per-unit costs measured 2026-12-14 on the development machine under load ~3 on 2 cores,
# so on the slow side): collection 42,000 pushes at ~30 pushes/s = ~1,400 core-s; learning 80 cells
# at ~15-25 core-s (10 fits of 1,000 epochs + 9 BAIT selections) = ~1,200-2,000 core-s; open-loop
# planning 2,400 problems at ~0.85 core-s (0.65 s SST + ~6 pushes executed) = ~2,000 core-s;
# closed loop 800 problems at ~1.7 core-s (1.4 s planning with replans + ~9 pushes) = ~1,400 core-s.
# Total ~6,000-6,800 core-s = 50-57 min on 2 cores, plus start-up and logging.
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
    time_limit: 1.0
    replan_time: 1.0
