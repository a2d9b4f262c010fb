# Push to edge (paper): push the (flipped) cracker box until a corner is at least 0.03 m
# beyond the table edge, centre of mass still on the table, so it can be grasped. Two
# cylinder obstacles (r = 0.04 m) stand between the starts and the +x edge. The authors'
# geometry (robot frame: starts x ~ U(0.1, 0.2), y ~ U(−0.8, −0.6); obstacles at
# (0.45, −0.6) and (0.45, −0.8); goal at the x = 0.76 edge) moved into our table frame
# (y + 0.7 m). They planned with r = 0.05 as a margin: here r = 0.04 and obstacle_margin 0.01.
name: push_to_edge
object: cracker_box
table:
  size: [1.52, 0.80]
obstacles:
  - {x: 0.45, y: 0.1, radius: 0.04, height: 0.1}
  - {x: 0.45, y: -0.1, radius: 0.04, height: 0.1}
obstacle_margin: 0.01
allow_overhang: ["+x"]   # the footprint may hang over the goal edge only; elsewhere it stays on the table
goal:
  kind: edge
  edges: ["+x"]
  overhang: 0.03          # corner beyond the edge for success: the paper's 0.03 m (the authors' script used 0.025)
# what SST plans to (the authors'): the centre 0.04 m inside the goal edge (±0.015 across it,
# ±0.3 along it), yaw within π/12 of the nearer of ±π/2 to the start's yaw, so the box's long
# side overhangs ≈ 0.067 m; success is judged by `goal`
target:
  kind: edge
  edge: "+x"
  inset: 0.04
  half_across: 0.015
  half_along: 0.3
  along_centre: 0.0
  yaws: [1.5707963267948966, -1.5707963267948966]   # ±π/2
  yaw_tolerance: 0.2617993877991494                 # π/12
starts:
  x: [0.1, 0.2]
  y: [-0.1, 0.1]
  yaw: [-3.141592653589793, 3.141592653589793]
# planner: SST and sampler settings are components.planning.tasks.PlannerConfig's defaults (OMPL's
# radii, the paper's 3 s anytime budget, b = 5 candidates, σ_d, metric rotation weight 0.5, the
# bounded plan-failure protocol); set any of them here or with --set planner.KEY=VALUE, and see
# the resolved values with `activepusher config task NAME`.
