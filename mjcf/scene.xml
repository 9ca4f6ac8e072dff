<!--
  The stage: the X-Carve gantry over a bare soil bed with a light. Plants (from a
  layout) or test markers are added by the code that builds a scene
  (lettuce_mj.beds.bed, lettuce_mj.sim.scene). Shadows and offscreen multisampling are off because they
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
  </worldbody>
</mujoco>
