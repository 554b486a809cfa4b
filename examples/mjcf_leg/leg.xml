<!-- A small MJCF leg in the style of musculoskeletal reinforcement-learning models (MyoLeg):
     muscles written as <general> actuators with muscle dynamics, gain and bias inherited through
     nested default classes, and as <muscle>; bodies, tendons and actuators split over include
     files; a mesh found through a meshdir relative to this file. Written for fibre-fem-hill's
     tests and README (BSD-3-Clause); the muscle names are MyoLeg's spellings. -->
<mujoco model="mjcf_leg">
  <compiler angle="radian" meshdir="assets" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 -9.81"/>
  <asset>
    <mesh name="shank" file="shank.obj"/>
  </asset>
  <default>
    <default class="leg">
      <geom rgba="0.8 0.7 0.6 1"/>
      <default class="leg_muscle">
        <general dyntype="muscle" gaintype="muscle" biastype="muscle" ctrllimited="true" ctrlrange="0 1"
                 gainprm="0.75 1.05 -1 200 0.5 1.6 10 1.3 1.4" biasprm="0.75 1.05 -1 200 0.5 1.6 10 1.3 1.4"/>
        <default class="leg_muscle_slow">
          <general dynprm="0.02 0.06 0"/>
        </default>
      </default>
    </default>
  </default>
  <include file="parts/body.xml"/>
  <include file="parts/tendons.xml"/>
  <include file="parts/actuators.xml"/>
</mujoco>
