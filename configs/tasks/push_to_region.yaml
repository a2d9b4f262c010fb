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
# planner: SST and sampler settings are components.planning.tasks.PlannerConfig's defaults (OMPL's
# radii, the paper's 3 s anytime budget, b = 5 candidates, σ_d, metric rotation weight 0.5, the
# bounded plan-failure protocol); set any of them here or with --set planner.KEY=VALUE, and see
# the resolved values with `activepusher config task NAME`.
