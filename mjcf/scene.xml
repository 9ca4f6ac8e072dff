<!--
  Default scene: the X-Carve gantry over a soil bed with a light and a few
  placeholder markers. Plant beds built from a layout replace the markers
  (see lettuce_mj.scene). Shadows and offscreen multisampling are off because they
  cost about 15x on software (llvmpipe) rendering.
-->
<mujoco model="xcarve scene">
  <include file="xcarve.xml"/>

  <statistic center="0.375 0.375 0.3" extent="1.0"/>

  <visual>
    <global offwidth="1024" offheight="1024" azimuth="120" elevation="-35"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.4 0.4 0.4" specular="0 0 0"/>
  </visual>

  <asset>
    <texture name="soil" type="2d" builtin="flat" rgb1="0.36 0.25 0.16" rgb2="0.28 0.19 0.12"
             mark="random" random="0.25" markrgb="0.45 0.33 0.22" width="512" height="512"/>
    <material name="soil" texture="soil" texrepeat="6 6" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0.375 0.375 2.5" dir="0 0 -1" directional="true" castshadow="false"
           diffuse="0.6 0.6 0.6"/>
    <geom name="bed" type="plane" size="0.6 0.6 0.05" pos="0.375 0.375 0" material="soil"/>
    <body name="marker_0" pos="0.2 0.3 0">
      <geom name="marker_0" type="cylinder" size="0.03 0.02" pos="0 0 0.02" rgba="0.2 0.7 0.2 1"
            contype="0" conaffinity="0"/>
    </body>
    <body name="marker_1" pos="0.55 0.6 0">
      <geom name="marker_1" type="cylinder" size="0.04 0.03" pos="0 0 0.03" rgba="0.8 0.2 0.2 1"
            contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
