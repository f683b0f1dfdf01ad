<!--
  REMUS 100 AUV (Prestero 2001, MIT MS thesis), the vehicle only; scene.xml adds the world.

  Frames. The MJCF world is z-up: MuJoCo world (x, y, z) = (north, -east, -depth), i.e. NED rotated
  by 180 deg about north. The body frame "remus" sits at the centre of buoyancy (CB) with
  x forward, y port, z up; Prestero's body frame (forward-starboard-down) is the same rotation
  T = diag(1, -1, -1) of it. auvsim.remus.vehicle converts with T; NED depth is -z_world.

  Inertia. Mass 30.48 kg; CG 0.0196 m below the CB (FSD r_g = (0, 0, 0.0196) -> MJCF (0, 0, -0.0196)).
  Prestero's Ixx = 0.177, Iyy = Izz = 3.45 kg m^2 are about the CB; MJCF wants them about the COM,
  shifted by the parallel-axis term m(|r_g|^2 I - r_g r_g^T):
    Ixx = 0.177 - 30.48 * 0.0196^2 = 0.16529, Iyy = 3.45 - 30.48 * 0.0196^2 = 3.43829, Izz = 3.45.
  (RemusVehicle overwrites mass, COM and inertia from RemusParams at load, so scenario overrides apply.)

  Gravity is OFF: weight W at the CG and buoyancy B at the CB are both part of the hand-applied
  hydrostatics in auvsim.remus.hydro (never both MuJoCo gravity and hand-applied weight).
  Fluid density and viscosity are 0: MuJoCo's own fluid model is not used; every hydrodynamic force and
  the added mass come from auvsim.remus (added mass implicitly, between mj_step1 and mj_step2).

  Integrator Euler (semi-implicit): the implicit added-mass scheme sets qfrc_applied between mj_step1
  and mj_step2 so that MuJoCo's qacc is exactly the added-mass acceleration; with no joint damping
  Euler integrates that acceleration as it is (implicitfast would give the same here).

  Geoms are visual only (contype = conaffinity = 0, no contacts). The two actuators carry the fin
  commands (rad, ctrlrange = fin travel +-15 deg) with zero gain: they exert nothing, the fin forces come
  from the hydrodynamics; they exist so that dm_control's action spec follows from the model.
-->
<mujoco model="remus100">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" gravity="0 0 0" density="0" viscosity="0" integrator="Euler">
    <flag contact="disable"/>
  </option>

  <default>
    <geom contype="0" conaffinity="0" group="1"/>
    <default class="fin">
      <geom type="box" rgba="0.15 0.15 0.15 1"/>
    </default>
    <site group="3" size="0.01"/>
  </default>

  <asset>
    <material name="hull" rgba="0.95 0.85 0.1 1" specular="0.3" shininess="0.5"/>
    <material name="nose" rgba="0.2 0.2 0.2 1"/>
  </asset>

  <worldbody>
    <body name="remus" pos="0 0 0">
      <freejoint name="root"/>
      <inertial pos="0 0 -0.0196" mass="30.48" diaginertia="0.1652908032 3.4382908032 3.45"/>
      <!-- hull: 1.33 m long, 0.191 m diameter; the CB is 0.611 m aft of the nose -->
      <geom name="hull" type="capsule" size="0.0955 0.5695" pos="-0.054 0 0" euler="0 1.5707963 0"
            material="hull"/>
      <geom name="nosecap" type="sphere" size="0.04" pos="0.57 0 0" material="nose"/>
      <!-- four fins at x_fin = -0.638 m: span 0.0857 m, chord 0.0776 m (area 6.65e-3 m^2) -->
      <geom name="rudder_top" class="fin" size="0.0388 0.004 0.0429" pos="-0.638 0 0.128"/>
      <geom name="rudder_bottom" class="fin" size="0.0388 0.004 0.0429" pos="-0.638 0 -0.128"/>
      <geom name="stern_port" class="fin" size="0.0388 0.0429 0.004" pos="-0.638 0.128 0"/>
      <geom name="stern_starboard" class="fin" size="0.0388 0.0429 0.004" pos="-0.638 -0.128 0"/>
      <site name="cb" pos="0 0 0"/>
      <site name="cg" pos="0 0 -0.0196"/>
      <site name="rudder" pos="-0.638 0 0.128"/>
      <site name="rudder_bottom" pos="-0.638 0 -0.128"/>
      <site name="stern_plane" pos="-0.638 -0.128 0"/>
      <site name="stern_plane_port" pos="-0.638 0.128 0"/>
    </body>
  </worldbody>

  <actuator>
    <!-- fin commands in rad; gain 0 so MuJoCo exerts nothing (the lift is in auvsim.remus.hydro) -->
    <general name="rudder" site="rudder" gear="1 0 0 0 0 0" gainprm="0" biasprm="0 0 0"
             ctrlrange="-0.2617993878 0.2617993878"/>
    <general name="stern_plane" site="stern_plane" gear="1 0 0 0 0 0" gainprm="0" biasprm="0 0 0"
             ctrlrange="-0.2617993878 0.2617993878"/>
  </actuator>
</mujoco>
