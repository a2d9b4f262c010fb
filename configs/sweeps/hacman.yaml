# The paper's RL baseline alone: HACMan trained on both tasks with the paper's budget of 100,000
# interactions a task (one run per task, as the authors' plotting script has it), evaluated closed
# loop on each task's planning problems every 5,000 interactions (configs/rl/hacman.yaml). The
# cells rl/TASK/hacman/seed0 resume from their checkpoints when the sweep is run again; at the
# rates `bench rl` measured, the two take at least ~12 h on the 2-core development machine
# (`activepusher sweep hacman --dry-run` says how long from the current settings).
name: hacman
description: HACMan, the paper's RL baseline, at the paper's budget on both tasks
objects: []
planning:
  enabled: false
hacman:
  tasks: [push_to_region, push_to_edge]
  seeds: [0]
  interactions: 100000
