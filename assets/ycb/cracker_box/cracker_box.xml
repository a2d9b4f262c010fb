<mujoco model="cracker_box">
  <!-- cracker_box: written by components.simulation.mjcf from its object config; the simulator resets placement, masses and contacts from the config when it composes a scene -->
  <compiler meshdir="." texturedir="." />
  <asset>
    <mesh name="collision_0" file="textured_coacd_0.stl" />
    <mesh name="collision_1" file="textured_coacd_1.stl" />
    <mesh name="visual" file="textured.obj" />
    <texture name="visual" type="2d" file="texture_map.png" />
    <material name="visual" texture="visual" specular="0.1" />
  </asset>
  <worldbody>
    <body name="object">
      <geom name="object_0" type="mesh" mesh="collision_0" pos="-0.000666295 -0.00115635 -0.00175743" quat="0.999988 -0.00484983 0.000349988 0" mass="0.26035" group="3" contype="0" conaffinity="0" rgba="0.85 0.55 0.2 1" />
      <geom name="object_1" type="mesh" mesh="collision_1" pos="-0.000666295 -0.00115635 -0.00175743" quat="0.999988 -0.00484983 0.000349988 0" mass="0.15065" group="3" contype="0" conaffinity="0" rgba="0.85 0.55 0.2 1" />
      <geom name="object_visual" type="mesh" mesh="visual" pos="-0.000666295 -0.00115635 -0.00175743" quat="0.999988 -0.00484983 0.000349988 0" material="visual" mass="0" group="2" contype="0" conaffinity="0" />
    </body>
  </worldbody>
</mujoco>
