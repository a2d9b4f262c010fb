# The test sweep: every stage of the pipeline on the smallest sizes that still exercise it
# (collection, BAIT rounds, both samplers, MuJoCo execution). Must finish in under a minute.
name: smoke
description: tiny end-to-end sweep for the tests
objects: [cracker_box]
data:
  n_pool: 60
  n_test: 20
  spare: 0.15
  seed: 0
learning:
  models: [residual]
  strategies: [random, bait]
  seeds: [0]
  initial: 4
  rounds: 2
  batch: 4
  labels: pool
  training:
    epochs: 30
planning:
  enabled: true
  tasks: [push_to_edge]
  samplers: [uniform, active]
  models: [residual-bait]
  data_sizes: [12]
  problems: 1
  repetitions: 1
  closed_loop: false
  planner:
    time_limit: 0.5
    batch_size: 500
