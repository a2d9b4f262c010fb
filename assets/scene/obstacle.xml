<mujoco model="obstacle">
  <!-- One fixed upright cylinder standing on the table (z = 0 is the table top). The simulator
       attaches it once per ObstacleConfig and sets radius, height and position from it. -->
  <worldbody>
    <body name="obstacle">
      <geom name="obstacle" type="cylinder" size="0.04 0.05" pos="0 0 0.05" contype="0" conaffinity="0" rgba="0.7 0.1 0.1 1"/>
    </body>
  </worldbody>
</mujoco>
