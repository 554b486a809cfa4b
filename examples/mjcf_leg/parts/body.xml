<mujoco>
  <worldbody>
    <site name="hip_front" pos="0.06 0 1.0"/>
    <site name="hip_back" pos="-0.06 0 1.0"/>
    <body name="thigh" pos="0 0 0.95" childclass="leg">
      <joint name="hip" type="hinge" axis="0 1 0" range="-1.2 1.2"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.05" mass="6"/>
      <site name="thigh_front" pos="0.06 0 -0.3"/>
      <site name="thigh_back" pos="-0.06 0 -0.3"/>
      <body name="shank" pos="0 0 -0.42">
        <joint name="knee" type="hinge" axis="0 1 0" range="-2.0 0"/>
        <geom type="mesh" mesh="shank" mass="3"/>
        <site name="shank_front" pos="0.05 0 -0.06"/>
        <site name="shank_back" pos="-0.05 0 -0.06"/>
      </body>
    </body>
  </worldbody>
</mujoco>
