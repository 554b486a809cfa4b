<mujoco>
  <actuator>
    <general name="glmax1_r" class="leg_muscle" tendon="glmax1_r_tendon"/>
    <general name="glmax2_r" class="leg_muscle" tendon="glmax2_r_tendon"/>
    <general name="recfem_r" class="leg_muscle" tendon="recfem_r_tendon"/>
    <general name="bflh_r" class="leg_muscle_slow" tendon="bflh_r_tendon"/>
    <muscle name="soleus_r" joint="knee" force="2000" vmax="8"/>
    <motor name="knee_motor" joint="knee" gear="10" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
