<!--
  Wonik Robotics Allegro Hand v4, right hand, written for second-grasp-jax from the
  published kinematic facts of the vendor's URDF (allegro_hand_ros,
  allegro_hand_description_right.urdf, v4; the same numbers appear in the MuJoCo
  Menagerie wonik_allegro model):
  * finger bases at (0, +-0.0435, -0.001542) (index, ring; rolled -+5 deg about x) and
    (0, 0, 0.0007) (middle); link lengths base 0.0164, proximal 0.054, medial 0.0384,
    distal-to-tip 0.0267 m; axes: base z (ab/adduction), the others y (flexion);
  * thumb base at (-0.0182, 0.019333, -0.045987), URDF rpy (pi, -1.48353, pi/2);
    links 0.0399 (offset -0.027, 0.005), 0.0177, 0.0514, tip 0.0423 m; axes -x, z, y, y;
  * joint ranges (rad): base [-0.47, 0.47], proximal [-0.196, 1.61], medial
    [-0.174, 1.709], distal [-0.227, 1.618]; thumb [0.263, 1.396], [-0.105, 1.163],
    [-0.189, 1.644], [-0.162, 1.719];
  * palm box 0.0408 x 0.113 x 0.095 m centred at (-0.0093, 0, -0.0475).
  Collision geometry is primitive only (capsules, spheres, one box), sized to the
  Allegro's 19.6 mm-wide links and 12 mm-radius fingertips. The palm faces +x, the
  fingers point along +z.
-->
<mujoco model="allegro_right">
  <compiler angle="radian" autolimits="true" eulerseq="XYZ"/>
  <default>
    <default class="allegro">
      <joint axis="0 1 0" damping="0.1" armature="0.001"/>
      <position kp="3" forcerange="-0.7 0.7"/>
      <geom density="800"/>
      <default class="abduct">
        <joint axis="0 0 1" range="-0.47 0.47"/>
      </default>
      <default class="proximal">
        <joint range="-0.196 1.61"/>
      </default>
      <default class="medial">
        <joint range="-0.174 1.709"/>
      </default>
      <default class="distal">
        <joint range="-0.227 1.618"/>
      </default>
      <default class="thumb_rotate">
        <joint axis="-1 0 0" range="0.263 1.396"/>
      </default>
      <default class="thumb_twist">
        <joint axis="0 0 1" range="-0.105 1.163"/>
      </default>
      <default class="thumb_medial">
        <joint range="-0.189 1.644"/>
      </default>
      <default class="thumb_distal">
        <joint range="-0.162 1.719"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="palm" childclass="allegro">
      <geom name="palm_box" type="box" size="0.0204 0.0565 0.0475" pos="-0.0093 0 -0.0475"/>
      <body name="index_base" pos="0 0.0435 -0.001542" euler="-0.0872665 0 0">
        <joint name="index_j0" class="abduct"/>
        <geom type="sphere" size="0.011" pos="0 0 0.008"/>
        <body name="index_proximal" pos="0 0 0.0164">
          <joint name="index_j1" class="proximal"/>
          <geom type="capsule" size="0.011" fromto="0 0 0.004 0 0 0.050"/>
          <body name="index_medial" pos="0 0 0.054">
            <joint name="index_j2" class="medial"/>
            <geom type="capsule" size="0.011" fromto="0 0 0.003 0 0 0.035"/>
            <body name="index_distal" pos="0 0 0.0384">
              <joint name="index_j3" class="distal"/>
              <geom type="capsule" size="0.011" fromto="0 0 0.003 0 0 0.018"/>
              <geom type="sphere" size="0.012" pos="0 0 0.0267"/>
            </body>
          </body>
        </body>
      </body>
      <body name="middle_base" pos="0 0 0.0007">
        <joint name="middle_j0" class="abduct"/>
        <geom type="sphere" size="0.011" pos="0 0 0.008"/>
        <body name="middle_proximal" pos="0 0 0.0164">
          <joint name="middle_j1" class="proximal"/>
          <geom type="capsule" size="0.011" fromto="0 0 0.004 0 0 0.050"/>
          <body name="middle_medial" pos="0 0 0.054">
            <joint name="middle_j2" class="medial"/>
            <geom type="capsule" size="0.011" fromto="0 0 0.003 0 0 0.035"/>
            <body name="middle_distal" pos="0 0 0.0384">
              <joint name="middle_j3" class="distal"/>
              <geom type="capsule" size="0.011" fromto="0 0 0.003 0 0 0.018"/>
              <geom type="sphere" size="0.012" pos="0 0 0.0267"/>
            </body>
          </body>
        </body>
      </body>
      <body name="ring_base" pos="0 -0.0435 -0.001542" euler="0.0872665 0 0">
        <joint name="ring_j0" class="abduct"/>
        <geom type="sphere" size="0.011" pos="0 0 0.008"/>
        <body name="ring_proximal" pos="0 0 0.0164">
          <joint name="ring_j1" class="proximal"/>
          <geom type="capsule" size="0.011" fromto="0 0 0.004 0 0 0.050"/>
          <body name="ring_medial" pos="0 0 0.054">
            <joint name="ring_j2" class="medial"/>
            <geom type="capsule" size="0.011" fromto="0 0 0.003 0 0 0.035"/>
            <body name="ring_distal" pos="0 0 0.0384">
              <joint name="ring_j3" class="distal"/>
              <geom type="capsule" size="0.011" fromto="0 0 0.003 0 0 0.018"/>
              <geom type="sphere" size="0.012" pos="0 0 0.0267"/>
            </body>
          </body>
        </body>
      </body>
      <body name="thumb_base" pos="-0.0182 0.019333 -0.045987" euler="3.14159 -1.48353 1.5708">
        <joint name="thumb_j0" class="thumb_rotate"/>
        <geom type="capsule" size="0.012" fromto="-0.010 0.004 0.010 -0.024 0.005 0.036"/>
        <body name="thumb_proximal" pos="-0.027 0.005 0.0399">
          <joint name="thumb_j1" class="thumb_twist"/>
          <geom type="sphere" size="0.011" pos="0 0 0.009"/>
          <body name="thumb_medial" pos="0 0 0.0177">
            <joint name="thumb_j2" class="thumb_medial"/>
            <geom type="capsule" size="0.011" fromto="0 0 0.004 0 0 0.047"/>
            <body name="thumb_distal" pos="0 0 0.0514">
              <joint name="thumb_j3" class="thumb_distal"/>
              <geom type="capsule" size="0.011" fromto="0 0 0.003 0 0 0.032"/>
              <geom type="sphere" size="0.012" pos="0 0 0.0423"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position joint="index_j0" class="allegro"/>
    <position joint="index_j1" class="allegro"/>
    <position joint="index_j2" class="allegro"/>
    <position joint="index_j3" class="allegro"/>
    <position joint="middle_j0" class="allegro"/>
    <position joint="middle_j1" class="allegro"/>
    <position joint="middle_j2" class="allegro"/>
    <position joint="middle_j3" class="allegro"/>
    <position joint="ring_j0" class="allegro"/>
    <position joint="ring_j1" class="allegro"/>
    <position joint="ring_j2" class="allegro"/>
    <position joint="ring_j3" class="allegro"/>
    <position joint="thumb_j0" class="allegro"/>
    <position joint="thumb_j1" class="allegro"/>
    <position joint="thumb_j2" class="allegro"/>
    <position joint="thumb_j3" class="allegro"/>
  </actuator>
</mujoco>
