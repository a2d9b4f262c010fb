# YCB cracker box lying on its broad face ("flipped"); used for push-to-edge.
name: cracker_box
size_xy: [0.1661, 0.2159]   # the collision mesh's extents at rest (the authors' visual-mesh box: [0.1636, 0.2138])
height: 0.0741   # (authors: 0.0717)
mass: 0.411
friction: 0.2          # object–table sliding friction (the authors' 0.2)
pusher_friction: 0.2   # object–pusher
condim: 4              # rolling friction never acts on flat faces: same results as 6 (measured), 1.2x faster
geometry: mesh         # the YCB collision pieces; `primitives` simulates the geoms below instead
mesh: {folder: ycb/cracker_box, collision: textured_coacd_*.stl, visual: textured.obj, mjcf: cracker_box.xml,
       up: [-0.0007, -0.0097, 1.0]}   # its resting pose: this mesh direction points up (a stable pose)
geoms:                 # the primitive model (resized to size_xy/height when they differ)
  - {type: box, half_size: [0.0818, 0.1069, 0.03585]}
