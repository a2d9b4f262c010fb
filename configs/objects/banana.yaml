# YCB banana: curved, light. A chain of four capsules (radius = half the height) along a
# circular arc in the table plane, bulging towards +x; the ends are at −x.
name: banana
size_xy: [0.0700, 0.1978]   # the collision mesh's extents at rest (the authors' visual-mesh box: [0.0692, 0.1976])
height: 0.0391   # (authors: 0.0363)
mass: 0.066
friction: 0.2
pusher_friction: 0.2
condim: 6
geometry: mesh         # the YCB collision pieces; `primitives` simulates the geoms below instead
mesh: {folder: ycb/banana, collision: textured_coacd_*.stl, visual: textured.obj, mjcf: banana.xml,
       up: [0.0776, -0.012, 0.9969]}   # its resting pose: this mesh direction points up (a stable pose)
geoms:                 # the primitive model (resized to size_xy/height when they differ)
  - {type: capsule, radius: 0.01955, fromto: [-0.01545, -0.07935, 0, 0.007428, -0.042849, 0]}
  - {type: capsule, radius: 0.01955, fromto: [0.007428, -0.042849, 0, 0.01545, 0.0, 0]}
  - {type: capsule, radius: 0.01955, fromto: [0.01545, 0.0, 0, 0.007428, 0.042849, 0]}
  - {type: capsule, radius: 0.01955, fromto: [0.007428, 0.042849, 0, -0.01545, 0.07935, 0]}
