# YCB mug: a cylinder with a handle.
name: mug
size_xy: [0.0930, 0.1053]
height: 0.0813
mass: 0.118
friction: 0.2
