<mujoco model="mustard_bottle">
  <!-- mustard_bottle: written by components.simulation.mjcf from its object config; the simulator resets placement, masses and contacts from the config when it composes a scene -->
  <compiler meshdir="." texturedir="." />
  <asset>
    <mesh name="collision_0" file="textured_coacd_0.stl" />
    <mesh name="collision_1" file="textured_coacd_1.stl" />
    <mesh name="collision_2" file="textured_coacd_2.stl" />
    <mesh name="visual" file="textured.obj" />
    <texture name="visual" type="2d" file="texture_map.png" />
    <material name="visual" texture="visual" specular="0.1" />
  </asset>
  <worldbody>
    <body name="object">
      <geom name="object_0" type="mesh" mesh="collision_0" pos="-0.000694921 -0.0168536 -0.00121841" quat="0.997021 0.000601794 0.0771299 0" mass="0.252251" group="3" contype="0" conaffinity="0" rgba="0.85 0.55 0.2 1" />
      <geom name="object_1" type="mesh" mesh="collision_1" pos="-0.000694921 -0.0168536 -0.00121841" quat="0.997021 0.000601794 0.0771299 0" mass="0.0306178" group="3" contype="0" conaffinity="0" rgba="0.85 0.55 0.2 1" />
      <geom name="object_2" type="mesh" mesh="collision_2" pos="-0.000694921 -0.0168536 -0.00121841" quat="0.997021 0.000601794 0.0771299 0" mass="0.320132" group="3" contype="0" conaffinity="0" rgba="0.85 0.55 0.2 1" />
      <geom name="object_visual" type="mesh" mesh="visual" pos="-0.000694921 -0.0168536 -0.00121841" quat="0.997021 0.000601794 0.0771299 0" material="visual" mass="0" group="2" contype="0" conaffinity="0" />
    </body>
  </worldbody>
</mujoco>
