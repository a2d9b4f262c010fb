# YCB mustard bottle lying on its side ("flipped"), long axis along y, cap towards +y;
# used for push-to-region. Mesh: uniform density over the collision pieces puts the centre of
# mass 1.6 cm towards the wide body end (−y), where the authors' point inertial at the mesh origin
# sat (1.7 cm). The primitive model instead concentrates mass towards the cap end (denser upper
# body, shoulder and cap), ~1.5 cm towards +y.
name: mustard_bottle
size_xy: [0.0970, 0.1928]   # the collision mesh's extents at rest (the authors' visual-mesh box: [0.0958, 0.1914])
height: 0.0591   # (authors: 0.0577)
mass: 0.603
friction: 0.2
pusher_friction: 0.2
condim: 6
geometry: mesh         # the YCB collision pieces; `primitives` simulates the geoms below instead
mesh: {folder: ycb/mustard_bottle, collision: textured_coacd_*.stl, visual: textured.obj, mjcf: mustard_bottle.xml,
       up: [-0.1538, 0.0012, 0.9881]}   # its resting pose: this mesh direction points up (a stable pose)
geoms:                 # the primitive model (resized to size_xy/height when they differ)
  - {type: box, pos: [0, -0.0507, 0], half_size: [0.0479, 0.045, 0.02885], density_scale: 0.5}   # lower body
  - {type: box, pos: [0, 0.0193, 0], half_size: [0.0479, 0.025, 0.02885], density_scale: 3.0}    # upper body
  - {type: box, pos: [0, 0.0553, 0], half_size: [0.032, 0.011, 0.022], density_scale: 3.0}       # shoulder
  - {type: cylinder, fromto: [0, 0.0663, 0, 0, 0.0957, 0], radius: 0.0145, density_scale: 3.0}  # cap
