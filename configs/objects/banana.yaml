# YCB banana: curved, light. A chain of four capsules (radius = half the height) along a
# circular arc in the table plane, bulging towards +x; the ends are at −x.
name: banana
size_xy: [0.0692, 0.1976]
height: 0.0363
mass: 0.066
friction: 0.2
pusher_friction: 0.2
condim: 6
geoms:
  - {type: capsule, radius: 0.01815, fromto: [-0.01645, -0.08065, 0, 0.007909, -0.043551, 0]}
  - {type: capsule, radius: 0.01815, fromto: [0.007909, -0.043551, 0, 0.01645, 0.0, 0]}
  - {type: capsule, radius: 0.01815, fromto: [0.01645, 0.0, 0, 0.007909, 0.043551, 0]}
  - {type: capsule, radius: 0.01815, fromto: [0.007909, 0.043551, 0, -0.01645, 0.08065, 0]}
