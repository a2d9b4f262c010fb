# YCB mustard bottle lying on its side, mass towards the cap end; used for push-to-region.
name: mustard_bottle
size_xy: [0.0958, 0.1914]
height: 0.0577
mass: 0.603
friction: 0.2
