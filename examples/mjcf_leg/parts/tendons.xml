<mujoco>
  <tendon>
    <spatial name="glmax1_r_tendon"><site site="hip_back"/><site site="thigh_back"/></spatial>
    <spatial name="glmax2_r_tendon"><site site="hip_back"/><site site="thigh_front"/></spatial>
    <spatial name="recfem_r_tendon"><site site="hip_front"/><site site="shank_front"/></spatial>
    <spatial name="bflh_r_tendon"><site site="hip_back"/><site site="shank_back"/></spatial>
  </tendon>
</mujoco>
