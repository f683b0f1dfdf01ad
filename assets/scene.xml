<!--
  The REMUS 100 in its world: water surface (z = 0, depth 0) and sea floor (z = -60 m, 60 m depth) as
  visual planes, and a light. MuJoCo world is (north, -east, up); NED depth = -z.
-->
<mujoco model="remus100 scene">
  <include file="remus100.xml"/>

  <statistic center="0 0 -2" extent="5"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="120" elevation="-20"/>
    <map znear="0.01" zfar="500"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.1 0.3 0.5" rgb2="0 0.05 0.15" width="512" height="512"/>
    <texture name="seabed" type="2d" builtin="checker" rgb1="0.55 0.5 0.35" rgb2="0.45 0.4 0.3"
             width="300" height="300" mark="edge" markrgb="0.4 0.35 0.25"/>
    <material name="seabed" texture="seabed" texuniform="true" texrepeat="0.2 0.2" reflectance="0"/>
    <material name="surface" rgba="0.2 0.5 0.8 0.3"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 20" dir="0 0 -1" directional="true" diffuse="0.8 0.8 0.8"/>
    <geom name="water_surface" type="plane" size="0 0 0.5" pos="0 0 0" material="surface"
          contype="0" conaffinity="0"/>
    <geom name="sea_floor" type="plane" size="0 0 0.5" pos="0 0 -60" material="seabed"
          contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
