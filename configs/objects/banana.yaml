# YCB banana: curved, light.
name: banana
size_xy: [0.0692, 0.1976]
height: 0.0363
mass: 0.066
friction: 0.2
