# The measured reproduction of the paper on one 2-core machine (`activepusher sweep reproduce`,
# then `activepusher report reproduce`): the paper's learning protocol in full, and its planning
# experiment under both planning protocols, paired on the same problems and models
# (`planning.protocol: both`; components/planning/protocol.py): the authors' (pool controls,
# scored by composing the pool's recorded effects, re-solved until exact, no horizon) and ours
# (`simulation`: continuous controls executed in MuJoCo, one SST call, 10-push horizon).
#
# The paper's learning protocol in full: 4 objects, pool 9,000 + test 1,000 pushes,
# mlp / residual x random / BAIT, 5 seeds, 10 initial + 9 rounds of 10, 1,000 epochs, the
# authors' raw input encoding. Both planning tasks at 10 / 50 / 100 pushes, uniform vs active
# sampling, MLP-random and residual-BAIT, open loop; plus closed loop for both tasks at 100 pushes,
# each protocol's own (ours: replan after every push within 1 s; the authors': the whole plan, then
# one 3 s replan from a valid pose short of the goal); the paper's budget: 3 s of anytime SST.
# Per-problem records with model seeds over every seed and more problems: reproduce-planning.yaml.
#
# Documented cuts against `paper`, to fit about 1.5 h on 2 cores with both protocols:
#   - planning.problems 20 (paper: 100) and planning.repetitions 1 (paper: 5): each point is 20
#     problems once, the same 20 under both protocols (but for the region starts the authors keep
#     inside the goal); --set planning.problems=100 is the paper's count (~5x the planning time);
#   - the authors' re-solve is capped at planner.resolve_attempts = 10 calls (they had no cap);
#     the report counts the problems that reached it (plan_capped_rate).
# Both protocols at 100 problems do not fit. Measured on the full sweep (2026-12-17, commit bd4cf33,
# the 2 cores quiet while it planned): 152 cells in 5,022 s; worker-seconds: training 1,618,
# acquisition 913, SST planning 5,868, plan execution 432; driver: collection 460 s. SST took
# 3.0 s per open-loop problem under ours and 3.0-5.9 s under the authors' (1.0-1.95 calls; none
# reached the cap). At 100 problems planning alone would take ~5x its ~50 min.
name: reproduce
description: the paper's learning protocol in full and its planning experiment under both protocols, paired, one 2-core machine in ~1.5 h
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
  protocol: both
  tasks: [push_to_region, push_to_edge]
  samplers: [uniform, active]
  models: [mlp-random, residual-bait]
  data_sizes: [10, 50, 100]
  problems: 20
  repetitions: 1
  closed_loop: false
  closed_loop_data_sizes: [100]
  planner:
    mode: anytime
    time_limit: 3.0
