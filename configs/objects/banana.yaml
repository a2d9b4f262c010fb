# YCB banana: curved, light. A chain of four capsules (radius = half the height) along a
# circular arc in the table plane, bulging towards +x; the ends are at −x.
name: banana
size_xy: [0.0714, 0.1977]   # the collision mesh's extents (the authors' visual-mesh box: [0.0692, 0.1976])
height: 0.0391   # (authors: 0.0363)
mass: 0.066
friction: 0.2
pusher_friction: 0.2
condim: 6
geometry: mesh         # the YCB collision pieces; `primitives` simulates the geoms below instead
mesh: {folder: ycb/banana, collision: textured_coacd_*.stl, visual: textured.obj, mjcf: banana.xml}
geoms:                 # the primitive model (resized to size_xy/height when they differ)
  - {type: capsule, radius: 0.01955, fromto: [-0.01615, -0.0793, 0, 0.007765, -0.042822, 0]}
  - {type: capsule, radius: 0.01955, fromto: [0.007765, -0.042822, 0, 0.01615, 0.0, 0]}
  - {type: capsule, radius: 0.01955, fromto: [0.01615, 0.0, 0, 0.007765, 0.042822, 0]}
  - {type: capsule, radius: 0.01955, fromto: [0.007765, 0.042822, 0, -0.01615, 0.0793, 0]}
