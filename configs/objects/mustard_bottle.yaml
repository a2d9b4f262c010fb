# YCB mustard bottle lying on its side ("flipped"), long axis along y, cap towards +y;
# used for push-to-region. Mass is concentrated towards the cap end (denser upper body,
# shoulder and cap), so the centre of mass sits ~1.5 cm off the bounding-box centre.
name: mustard_bottle
size_xy: [0.0958, 0.1914]
height: 0.0577
mass: 0.603
friction: 0.2
pusher_friction: 0.2
condim: 6
geoms:
  - {type: box, pos: [0, -0.0507, 0], half_size: [0.0479, 0.045, 0.02885], density_scale: 0.5}   # lower body
  - {type: box, pos: [0, 0.0193, 0], half_size: [0.0479, 0.025, 0.02885], density_scale: 3.0}    # upper body
  - {type: box, pos: [0, 0.0553, 0], half_size: [0.032, 0.011, 0.022], density_scale: 3.0}       # shoulder
  - {type: cylinder, fromto: [0, 0.0663, 0, 0, 0.0957, 0], radius: 0.0145, density_scale: 3.0}  # cap
