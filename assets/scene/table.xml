<mujoco model="push_scene">
  <!-- The work scene: a finite table (top surface at z = 0, the world frame is the table frame)
       and the pusher rod on x/y slide joints with position servos. The numbers here are the
       defaults, so the file can be viewed alone; components/simulation/scene.py sets every one
       of them from TableConfig / SimConfig when it composes a scene, then attaches the object
       (assets/ycb/*/*.xml or assets/NAME/object.xml) and the obstacles (obstacle.xml). -->
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" solver="Newton" iterations="50"/>
  <visual>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5"/>
  </visual>
  <worldbody>
    <light name="top" pos="0 0 1.5" dir="0 0 -1" diffuse="0.4 0.4 0.4"/>
    <geom name="table" type="box" size="0.76 0.4 0.025" pos="0 0 -0.025" contype="0" conaffinity="0" rgba="0.6 0.6 0.6 1"/>
    <body name="pusher">
      <joint name="pusher_x" type="slide" axis="1 0 0"/>
      <joint name="pusher_y" type="slide" axis="0 1 0"/>
      <geom name="pusher" type="capsule" size="0.01" fromto="0 0 0.012 0 0 0.15" mass="1" contype="0" conaffinity="0" rgba="0.2 0.3 0.8 1"/>
    </body>
  </worldbody>
  <actuator>
    <position name="servo_x" joint="pusher_x" kp="20000" kv="400"/>
    <position name="servo_y" joint="pusher_y" kp="20000" kv="400"/>
  </actuator>
</mujoco>
