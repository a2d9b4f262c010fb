# YCB cracker box lying on its broad face ("flipped"); used for push-to-edge.
name: cracker_box
size_xy: [0.1636, 0.2138]
height: 0.0717
mass: 0.411
friction: 0.2
