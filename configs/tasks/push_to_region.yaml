# Push to region (paper, Fig. planning tasks): push the mustard bottle into a 0.1 m × 0.1 m
# square at the table centre, any yaw. Starts: the authors' x ~ U(−0.2, 0.2),
# y ~ U(−0.9, −0.5) in their robot frame = y ~ U(−0.2, 0.2) in our table frame (theirs + 0.7 m),
# any yaw; starts already in the goal are redrawn.
name: push_to_region
object: mustard_bottle
table:
  size: [1.52, 0.80]
obstacles: []
obstacle_margin: 0.01
allow_overhang: []       # the whole footprint stays on the table top
goal:
  kind: region
  centre: [0.0, 0.0]
  size: [0.1, 0.1]
# what SST plans to (the authors'): the centre within ±0.015 m of the table centre, yaw 0 ± π/12,
# so plans end well inside the goal instead of on its boundary; success is judged by `goal`
target:
  kind: region
  centre: [0.0, 0.0]
  half_size: [0.015, 0.015]
  yaws: [0.0]
  yaw_tolerance: 0.2617993877991494   # π/12
starts:
  x: [-0.2, 0.2]
  y: [-0.2, 0.2]
  yaw: [-3.141592653589793, 3.141592653589793]
planner:
  time_limit: 3.0
  mode: anytime      # refine for the whole budget, as the paper's SST runs did; 'first' stops at the first solution
  selection_radius: 0.2
  pruning_radius: 0.1
  goal_bias: 0.05
  batch_size: 10000
  candidates: 5
  motion_checks: 6
  replan_time: 1.0
  max_pushes: 10
  metric_rotation_weight: 0.5   # SST's SE(2) metric (OMPL's default, the authors'); path length uses it too
  plan_failures: bounded        # or 'resolve': the authors' re-solve until exact, at most resolve_attempts
  resolve_attempts: 10
