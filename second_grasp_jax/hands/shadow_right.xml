<!--
  Shadow Hand E3M5, right hand: a collision-only derivative of the MJX test model
  `mujoco/mjx/test_data/shadow_hand/right_hand.xml` from the mujoco-mjx 3.17.0 wheel
  (itself from MuJoCo Menagerie; Shadow Robot Company, Apache-2.0, see
  shadow_LICENSE.md). Changes, made for second-grasp-jax:
  * forearm and the two wrist joints (WRJ1, WRJ2) removed: the hand is rooted at
    rh_palm; second_grasp_jax.hands adds a 6-DoF floating wrist above it;
  * visual meshes removed; the two mesh collision geoms of each distal phalanx were
    replaced by capsules fitted to the mesh's bounding box, knuckle cylinders by
    capsules (MJX collides primitives far better than meshes);
  * option/custom/tendon/asset blocks removed (the scene sets the physics options).
  Kinematics (body positions, joint axes and ranges) are unchanged.
-->
<mujoco model="right_shadow_hand">
  <compiler angle="radian" autolimits="true" />
  <default>
    <default class="right_hand">
      <joint axis="1 0 0" damping="0.05" armature="0.0002" />
      <position forcerange="-1 1" />
      <default class="thumb">
        <default class="thbase">
          <joint axis="0 0 -1" range="-1.0472 1.0472" />
          <position kp="0.4" ctrlrange="-1.0472 1.0472" forcerange="-3 3" />
        </default>
        <default class="thproximal">
          <joint range="0 1.22173" />
          <position ctrlrange="0 1.22173" forcerange="-2 2" />
        </default>
        <default class="thhub">
          <joint range="-0.20944 0.20944" />
          <position kp="0.5" ctrlrange="-0.20944 0.20944" />
        </default>
        <default class="thmiddle">
          <joint axis="0 -1 0" range="-0.698132 0.698132" />
          <position kp="1.5" ctrlrange="-0.698132 0.698132" />
        </default>
        <default class="thdistal">
          <joint range="-0.261799 1.5708" />
          <position ctrlrange="-0.261799 1.5708" />
        </default>
      </default>
      <default class="metacarpal">
        <joint axis="0.573576 0 0.819152" range="0 0.785398" />
        <position ctrlrange="0 0.785398" />
      </default>
      <default class="knuckle">
        <joint axis="0 -1 0" range="-0.349066 0.349066" />
        <position ctrlrange="-0.349066 0.349066" />
      </default>
      <default class="proximal">
        <joint range="-0.261799 1.5708" />
        <position ctrlrange="-0.261799 1.5708" />
      </default>
      <default class="middle_distal">
        <joint range="0 1.5708" />
        <position kp="0.5" ctrlrange="0 3.1415" />
      </default>
    </default>
  </default>
  <worldbody>
    <body name="rh_palm" childclass="right_hand">
      <inertial mass="0.3" pos="0 0 0.035" quat="1 0 0 1" diaginertia="0.0005287 0.0003581 0.000191" />
      <geom size="0.031 0.0035 0.049" pos="0.011 0.0085 0.038" type="box" />
      <geom size="0.018 0.0085 0.049" pos="-0.002 -0.0035 0.038" type="box" />
      <geom size="0.013 0.0085 0.005" pos="0.029 -0.0035 0.082" type="box" />
      <geom size="0.013 0.007 0.009" pos="0.0265 -0.001 0.07" quat="0.987241 0.0990545 0.0124467 0.124052" type="box" />
      <geom size="0.0105 0.0135 0.012" pos="0.0315 -0.0085 0.001" type="box" />
      <geom size="0.011 0.0025 0.015" pos="0.0125 -0.015 0.004" quat="0.971338 0 0 -0.237703" type="box" />
      <geom size="0.009 0.012 0.002" pos="0.011 0 0.089" type="box" />
      <geom size="0.01 0.012 0.02" pos="-0.03 0 0.009" type="box" />
      <body name="rh_ffknuckle" pos="0.033 0 0.095">
        <inertial mass="0.008" pos="0 0 0" quat="0.5 0.5 -0.5 0.5" diaginertia="3.2e-07 2.6e-07 2.6e-07" />
        <joint name="rh_FFJ4" class="knuckle" />
        <geom size="0.009 0.009" quat="1 0 1 0" type="capsule" />
        <body name="rh_ffproximal">
          <inertial mass="0.03" pos="0 0 0.0225" quat="1 0 0 1" diaginertia="1e-05 9.8e-06 1.8e-06" />
          <joint name="rh_FFJ3" class="proximal" />
          <geom size="0.009 0.02" pos="0 0 0.025" type="capsule" />
          <body name="rh_ffmiddle" pos="0 0 0.045">
            <inertial mass="0.017" pos="0 0 0.0125" quat="1 0 0 1" diaginertia="2.7e-06 2.6e-06 8.7e-07" />
            <joint name="rh_FFJ2" class="middle_distal" />
            <geom size="0.009 0.0125" pos="0 0 0.0125" type="capsule" />
            <body name="rh_ffdistal" pos="0 0 0.025">
              <inertial mass="0.013" pos="0 0 0.0130769" quat="1 0 0 1" diaginertia="1.28092e-06 1.12092e-06 5.3e-07" />
              <joint name="rh_FFJ1" class="middle_distal" />
              <geom type="capsule" size="0.0085" fromto="0 0 0.0125 0 0 0.0235" />
            </body>
          </body>
        </body>
      </body>
      <body name="rh_mfknuckle" pos="0.011 0 0.099">
        <inertial mass="0.008" pos="0 0 0" quat="0.5 0.5 -0.5 0.5" diaginertia="3.2e-07 2.6e-07 2.6e-07" />
        <joint name="rh_MFJ4" class="knuckle" />
        <geom size="0.009 0.009" quat="1 0 1 0" type="capsule" />
        <body name="rh_mfproximal">
          <inertial mass="0.03" pos="0 0 0.0225" quat="1 0 0 1" diaginertia="1e-05 9.8e-06 1.8e-06" />
          <joint name="rh_MFJ3" class="proximal" />
          <geom size="0.009 0.02" pos="0 0 0.025" type="capsule" />
          <body name="rh_mfmiddle" pos="0 0 0.045">
            <inertial mass="0.017" pos="0 0 0.0125" quat="1 0 0 1" diaginertia="2.7e-06 2.6e-06 8.7e-07" />
            <joint name="rh_MFJ2" class="middle_distal" />
            <geom size="0.009 0.0125" pos="0 0 0.0125" type="capsule" />
            <body name="rh_mfdistal" pos="0 0 0.025">
              <inertial mass="0.013" pos="0 0 0.0130769" quat="1 0 0 1" diaginertia="1.28092e-06 1.12092e-06 5.3e-07" />
              <joint name="rh_MFJ1" class="middle_distal" />
              <geom type="capsule" size="0.0085" fromto="0 0 0.0125 0 0 0.0235" />
            </body>
          </body>
        </body>
      </body>
      <body name="rh_rfknuckle" pos="-0.011 0 0.095">
        <inertial mass="0.008" pos="0 0 0" quat="0.5 0.5 -0.5 0.5" diaginertia="3.2e-07 2.6e-07 2.6e-07" />
        <joint name="rh_RFJ4" class="knuckle" axis="0 1 0" />
        <geom size="0.009 0.009" quat="1 0 1 0" type="capsule" />
        <body name="rh_rfproximal">
          <inertial mass="0.03" pos="0 0 0.0225" quat="1 0 0 1" diaginertia="1e-05 9.8e-06 1.8e-06" />
          <joint name="rh_RFJ3" class="proximal" />
          <geom size="0.009 0.02" pos="0 0 0.025" type="capsule" />
          <body name="rh_rfmiddle" pos="0 0 0.045">
            <inertial mass="0.017" pos="0 0 0.0125" quat="1 0 0 1" diaginertia="2.7e-06 2.6e-06 8.7e-07" />
            <joint name="rh_RFJ2" class="middle_distal" />
            <geom size="0.009 0.0125" pos="0 0 0.0125" type="capsule" />
            <body name="rh_rfdistal" pos="0 0 0.025">
              <inertial mass="0.013" pos="0 0 0.0130769" quat="1 0 0 1" diaginertia="1.28092e-06 1.12092e-06 5.3e-07" />
              <joint name="rh_RFJ1" class="middle_distal" />
              <geom type="capsule" size="0.0085" fromto="0 0 0.0125 0 0 0.0235" />
            </body>
          </body>
        </body>
      </body>
      <body name="rh_lfmetacarpal" pos="-0.033 0 0.02071">
        <inertial mass="0.03" pos="0 0 0.04" quat="1 0 0 1" diaginertia="1.638e-05 1.45e-05 4.272e-06" />
        <joint name="rh_LFJ5" class="metacarpal" />
        <geom size="0.011 0.012 0.025" pos="0.002 0 0.033" type="box" />
        <body name="rh_lfknuckle" pos="0 0 0.06579">
          <inertial mass="0.008" pos="0 0 0" quat="0.5 0.5 -0.5 0.5" diaginertia="3.2e-07 2.6e-07 2.6e-07" />
          <joint name="rh_LFJ4" class="knuckle" axis="0 1 0" />
          <geom size="0.009 0.009" quat="1 0 1 0" type="capsule" />
          <body name="rh_lfproximal">
            <inertial mass="0.03" pos="0 0 0.0225" quat="1 0 0 1" diaginertia="1e-05 9.8e-06 1.8e-06" />
            <joint name="rh_LFJ3" class="proximal" />
            <geom size="0.009 0.02" pos="0 0 0.025" type="capsule" />
            <body name="rh_lfmiddle" pos="0 0 0.045">
              <inertial mass="0.017" pos="0 0 0.0125" quat="1 0 0 1" diaginertia="2.7e-06 2.6e-06 8.7e-07" />
              <joint name="rh_LFJ2" class="middle_distal" />
              <geom size="0.009 0.0125" pos="0 0 0.0125" type="capsule" />
              <body name="rh_lfdistal" pos="0 0 0.025">
                <inertial mass="0.013" pos="0 0 0.0130769" quat="1 0 0 1" diaginertia="1.28092e-06 1.12092e-06 5.3e-07" />
                <joint name="rh_LFJ1" class="middle_distal" />
                <geom type="capsule" size="0.0085" fromto="0 0 0.0125 0 0 0.0235" />
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="rh_thbase" pos="0.034 -0.00858 0.029" quat="0.92388 0 0.382683 0">
        <inertial mass="0.01" pos="0 0 0" diaginertia="1.6e-07 1.6e-07 1.6e-07" />
        <joint name="rh_THJ5" class="thbase" />
        <geom size="0.013" type="sphere" />
        <body name="rh_thproximal">
          <inertial mass="0.04" pos="0 0 0.019" diaginertia="1.36e-05 1.36e-05 3.13e-06" />
          <joint name="rh_THJ4" class="thproximal" />
          <geom size="0.0105 0.009" pos="0 0 0.02" type="capsule" />
          <body name="rh_thhub" pos="0 0 0.038">
            <inertial mass="0.005" pos="0 0 0" diaginertia="1e-06 1e-06 3e-07" />
            <joint name="rh_THJ3" class="thhub" />
            <geom size="0.011" type="sphere" />
            <body name="rh_thmiddle">
              <inertial mass="0.02" pos="0 0 0.016" diaginertia="5.1e-06 5.1e-06 1.21e-06" />
              <joint name="rh_THJ2" class="thmiddle" />
              <geom size="0.009 0.009" pos="0 0 0.012" type="capsule" />
              <geom size="0.01" pos="0 0 0.03" type="sphere" />
              <body name="rh_thdistal" pos="0 0 0.032" quat="1 0 0 -1">
                <inertial mass="0.017" pos="0 0 0.0145588" quat="1 0 0 1" diaginertia="2.37794e-06 2.27794e-06 1e-06" />
                <joint name="rh_THJ1" class="thdistal" />
                <geom type="capsule" size="0.0095" fromto="0 0 0.013 0 0 0.0255" />
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="rh_thproximal" body2="rh_thmiddle" />
  </contact>
  <actuator>
    <position name="rh_A_THJ5" joint="rh_THJ5" class="thbase" />
    <position name="rh_A_THJ4" joint="rh_THJ4" class="thproximal" />
    <position name="rh_A_THJ3" joint="rh_THJ3" class="thhub" />
    <position name="rh_A_THJ2" joint="rh_THJ2" class="thmiddle" />
    <position name="rh_A_THJ1" joint="rh_THJ1" class="thdistal" />
    <position name="rh_A_FFJ4" joint="rh_FFJ4" class="knuckle" />
    <position name="rh_A_FFJ3" joint="rh_FFJ3" class="proximal" />
    <position name="rh_A_FFJ2" joint="rh_FFJ2" class="middle_distal" />
    <position name="rh_A_FFJ1" joint="rh_FFJ1" class="middle_distal" />
    <position name="rh_A_MFJ4" joint="rh_MFJ4" class="knuckle" />
    <position name="rh_A_MFJ3" joint="rh_MFJ3" class="proximal" />
    <position name="rh_A_MFJ2" joint="rh_MFJ2" class="middle_distal" />
    <position name="rh_A_MFJ1" joint="rh_MFJ1" class="middle_distal" />
    <position name="rh_A_RFJ4" joint="rh_RFJ4" class="knuckle" />
    <position name="rh_A_RFJ3" joint="rh_RFJ3" class="proximal" />
    <position name="rh_A_RFJ2" joint="rh_RFJ2" class="middle_distal" />
    <position name="rh_A_RFJ1" joint="rh_RFJ1" class="middle_distal" />
    <position name="rh_A_LFJ5" joint="rh_LFJ5" class="metacarpal" />
    <position name="rh_A_LFJ4" joint="rh_LFJ4" class="knuckle" />
    <position name="rh_A_LFJ3" joint="rh_LFJ3" class="proximal" />
    <position name="rh_A_LFJ2" joint="rh_LFJ2" class="middle_distal" />
    <position name="rh_A_LFJ1" joint="rh_LFJ1" class="middle_distal" />
  </actuator>
</mujoco>