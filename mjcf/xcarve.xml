<!--
  X-Carve camera gantry of the LettuceThink microfarming robot.

  World frame: z up, metres. The workspace origin (gantry home, Grbl WPos 0,0) is
  world (0, 0); the bed surface is the plane z = 0. The y gantry beam slides along
  world y on two side rails, the x carriage slides along the beam in world x, and
  the z tool plate slides vertically below the carriage (joint z: 0 = home, the
  top of its travel; negative = down). The camera at the tool tip looks
  straight down: image columns grow with world +x, image rows grow with world -y.
-->
<mujoco model="xcarve">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="xcarve">
      <joint type="slide" damping="160" armature="0.05" range="0 0.75"/>
      <position kp="2500" forcerange="-250 250" ctrlrange="0 0.75"/>
      <default class="visual">
        <geom type="box" contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <geom type="box" group="3" contype="0" conaffinity="0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="aluminium" rgba="0.72 0.74 0.76 1" specular="0.3"/>
    <material name="carriage" rgba="0.15 0.15 0.17 1"/>
    <material name="lens" rgba="0.05 0.05 0.08 1"/>
  </asset>

  <worldbody>
    <body name="frame" childclass="xcarve">
      <!-- Legs stand outside the camera's footprint (about 330 mm across at 0.4 m) at every
           workspace position, so the frame never shows in the images. -->
      <geom class="visual" name="rail_left" size="0.02 0.64 0.02" pos="-0.27 0.375 0.62" material="aluminium"/>
      <geom class="visual" name="rail_right" size="0.02 0.64 0.02" pos="1.02 0.375 0.62" material="aluminium"/>
      <geom class="visual" name="leg_fl" size="0.02 0.02 0.31" pos="-0.27 -0.25 0.31" material="aluminium"/>
      <geom class="visual" name="leg_fr" size="0.02 0.02 0.31" pos="1.02 -0.25 0.31" material="aluminium"/>
      <geom class="visual" name="leg_bl" size="0.02 0.02 0.31" pos="-0.27 1.0 0.31" material="aluminium"/>
      <geom class="visual" name="leg_br" size="0.02 0.02 0.31" pos="1.02 1.0 0.31" material="aluminium"/>
    </body>

    <body name="y_gantry" childclass="xcarve">
      <joint name="y" axis="0 1 0"/>
      <inertial pos="0.375 0 0.66" mass="2.5" diaginertia="0.12 0.002 0.12"/>
      <geom class="visual" name="beam" size="0.665 0.03 0.03" pos="0.375 0 0.67" material="aluminium"/>
      <geom class="collision" size="0.665 0.03 0.03" pos="0.375 0 0.67"/>

      <body name="x_carriage">
        <joint name="x" axis="1 0 0"/>
        <!-- 0.55 kg here and 0.25 kg on the z plate: the x axis still moves 0.8 kg. -->
        <inertial pos="0 0 0.6" mass="0.55" diaginertia="0.002 0.002 0.002"/>
        <geom class="visual" name="carriage" size="0.05 0.05 0.05" pos="0 -0.05 0.67" material="carriage"/>
        <geom class="collision" size="0.05 0.05 0.05" pos="0 -0.05 0.67"/>

        <!-- The z home height (joint z = 0) is set by the scene builder
             (lettuce_mj.sim.scene.gantry_spec); this value is the default. The plate
             travels 65 mm down from home. Gravity is compensated (gravcomp), as the
             X-Carve's lead screw holds the z carriage. -->
        <body name="z_plate" pos="0 0 0.4" gravcomp="1">
          <joint name="z" axis="0 0 1" range="-0.065 0"/>
          <inertial pos="0 0 0.02" mass="0.25" diaginertia="0.0002 0.0002 0.0002"/>
          <geom class="visual" name="z_plate" size="0.03 0.03 0.01" pos="0 0 0.02" material="carriage"/>
          <geom class="visual" name="lens" type="cylinder" size="0.012 0.008" pos="0 0 0.005" material="lens"/>
          <camera name="top" pos="0 0 0" xyaxes="1 0 0 0 1 0" fovy="45"/>
          <site name="tool_tip" pos="0 0 0" size="0.005"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position class="xcarve" name="x" joint="x"/>
    <position class="xcarve" name="y" joint="y"/>
    <position class="xcarve" name="z" joint="z" ctrlrange="-0.065 0"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0 0" ctrl="0 0 0"/>
  </keyframe>
</mujoco>
