# YCB mug standing upright: a cylinder (the cup, diameter = extent x) with a handle on −y
# (where the YCB mesh has it).
# The handle is made denser so it carries ~8% of the mass, as a real mug's handle does.
name: mug
size_xy: [0.0940, 0.1049]   # the collision mesh's extents at rest (the authors' visual-mesh box: [0.0930, 0.1053])
height: 0.0828   # (authors: 0.0813)
mass: 0.118
friction: 0.2
pusher_friction: 0.2
condim: 6
geometry: mesh         # the YCB collision pieces; `primitives` simulates the geoms below instead
mesh: {folder: ycb/mug, collision: textured_coacd_*.stl, visual: textured.obj, mjcf: mug.xml,
       up: [-0.0205, -0.0112, 0.9997]}   # its resting pose: this mesh direction points up (a stable pose)
geoms:                 # the primitive model (resized to size_xy/height when they differ)
  - {type: cylinder, radius: 0.0465, fromto: [0, 0.00615, -0.04065, 0, 0.00615, 0.04065]}  # cup
  - {type: box, pos: [0, -0.044575, 0.005], half_size: [0.006, 0.008075, 0.025], density_scale: 5.0}  # handle
