<!--
  Franka Research 3 arm (no gripper) carrying a pen holder with a handle for the learner's hand.

  Kinematics: Franka's published modified Denavit-Hartenberg table (Craig convention), one body
  per link; a body's pos/quat is RotX(alpha_{i-1}) TransX(a_{i-1}) TransZ(d_i), i.e.
  pos = (a, -sin(alpha) d, cos(alpha) d), quat = (cos(alpha/2), sin(alpha/2), 0, 0):

      joint   a (m)     d (m)   alpha (rad)
        1     0         0.333   0
        2     0         0       -pi/2
        3     0         0.316    pi/2
        4     0.0825    0        pi/2
        5    -0.0825    0.384   -pi/2
        6     0         0        pi/2
        7     0.088     0        pi/2
   flange     0         0.107    0

  Joint position and velocity limits, torque limits (87 N m joints 1-4, 12 N m joints 5-7):
  Franka's FR3 specification. Link masses, centres of mass and principal inertias: the figures
  of the MuJoCo Menagerie FR3 model (Apache-2.0, see NOTICE). Joint friction, damping and rotor
  inertia are scene parameters ([robot] in the protocol), not part of this file.

  Geometry is simple capsules (visual only); the only colliding geom is the pen tip.
  Sites: "pen_tip" (lowest point of the tip sphere; the controlled point) and "handle" (where
  the learner's hand force is applied). The pen points along the flange z axis.
  The velocity limits are kept in the custom numeric "dq_max" (MJCF has no joint velocity limit),
  with the FR3's position-based velocity limit: towards a position limit the joint may move at
  most -dq_offset + sqrt(2 dq_decel d), d the distance to that limit (rad/s, rad/s^2; Franka's
  FR3 limits as libfranka publishes them, "position_based_velocity_limits").
-->
<mujoco model="fr3_pen">
  <compiler angle="radian" autolimits="true"/>

  <custom>
    <numeric name="dq_max" data="2.62 2.62 2.62 2.62 5.26 4.18 5.26"/>
    <numeric name="dtau_max" data="1000 1000 1000 1000 1000 1000 1000"/>
    <numeric name="dq_offset" data="0.30 0.20 0.20 0.30 0.35 0.35 0.35"/>
    <numeric name="dq_decel" data="6.0 2.585 3.5 4.0 17.0 5.5 17.0"/>
  </custom>

  <worldbody>
    <body name="fr3_link0">
      <geom name="link0_visual" type="capsule" fromto="0 0 0.02 0 0 0.2" size="0.07"
            contype="0" conaffinity="0" rgba="0.9 0.9 0.9 1"/>
      <body name="fr3_link1" pos="0 0 0.333">
        <inertial pos="4.128e-07 -0.0181251 -0.0386036" quat="0.998098 -0.0605364 0.00380499 0.0110109"
                  mass="2.92747" diaginertia="0.0239286 0.0227246 0.00610634"/>
        <joint name="fr3_joint1" axis="0 0 1" range="-2.7437 2.7437" actuatorfrcrange="-87 87"/>
        <geom type="capsule" fromto="0 0 -0.13 0 0 0" size="0.06" contype="0" conaffinity="0"
              rgba="0.95 0.95 0.95 1"/>
        <body name="fr3_link2" quat="0.7071067811865476 -0.7071067811865476 0 0">
          <inertial pos="0.00318289 -0.0743222 0.00881461" quat="0.502599 0.584437 -0.465998 0.434366"
                    mass="2.93554" diaginertia="0.0629567 0.0411924 0.0246371"/>
          <joint name="fr3_joint2" axis="0 0 1" range="-1.7837 1.7837" actuatorfrcrange="-87 87"/>
          <geom type="capsule" fromto="0 0 0 0 -0.25 0" size="0.06" contype="0" conaffinity="0"
                rgba="0.95 0.95 0.95 1"/>
          <body name="fr3_link3" pos="0 -0.316 0" quat="0.7071067811865476 0.7071067811865476 0 0">
            <inertial pos="0.0407016 -0.00482006 -0.0289731" quat="0.921025 -0.244161 0.155272 0.260745"
                      mass="2.2449" diaginertia="0.0267409 0.0189869 0.0171587"/>
            <joint name="fr3_joint3" axis="0 0 1" range="-2.9007 2.9007" actuatorfrcrange="-87 87"/>
            <geom type="capsule" fromto="0 0 -0.08 0.0825 0 0" size="0.055" contype="0"
                  conaffinity="0" rgba="0.95 0.95 0.95 1"/>
            <body name="fr3_link4" pos="0.0825 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
              <inertial pos="-0.0459101 0.0630493 -0.00851879" quat="0.438018 0.803311 0.00937812 0.403414"
                        mass="2.6156" diaginertia="0.05139 0.0372717 0.0160047"/>
              <joint name="fr3_joint4" axis="0 0 1" range="-3.0421 -0.1518" actuatorfrcrange="-87 87"/>
              <geom type="capsule" fromto="0 0 0 -0.0825 0.2 0" size="0.055" contype="0"
                    conaffinity="0" rgba="0.95 0.95 0.95 1"/>
              <body name="fr3_link5" pos="-0.0825 0.384 0" quat="0.7071067811865476 -0.7071067811865476 0 0">
                <inertial pos="-0.00160396 0.0292536 -0.0972966" quat="0.919031 0.125604 0.0751531 -0.366003"
                          mass="2.32712" diaginertia="0.0579335 0.0449144 0.0130634"/>
                <joint name="fr3_joint5" axis="0 0 1" range="-2.8065 2.8065" actuatorfrcrange="-12 12"/>
                <geom type="capsule" fromto="0 0 -0.2 0 0 -0.02" size="0.05" contype="0"
                      conaffinity="0" rgba="0.95 0.95 0.95 1"/>
                <body name="fr3_link6" quat="0.7071067811865476 0.7071067811865476 0 0">
                  <inertial pos="0.0597131 -0.0410295 -0.0101693" quat="0.621301 0.552665 0.510011 0.220081"
                            mass="1.81704" diaginertia="0.0175039 0.0161123 0.00193529"/>
                  <joint name="fr3_joint6" axis="0 0 1" range="0.5445 4.5169" actuatorfrcrange="-12 12"/>
                  <geom type="capsule" fromto="0 0 0 0.088 0 0" size="0.05" contype="0"
                        conaffinity="0" rgba="0.95 0.95 0.95 1"/>
                  <body name="fr3_link7" pos="0.088 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
                    <inertial pos="0.00452258 0.00862619 -0.0161633" quat="0.727579 0.0978688 -0.24906 0.63168"
                              mass="0.627143" diaginertia="0.000223836 0.000223642 5.64132e-07"/>
                    <joint name="fr3_joint7" axis="0 0 1" range="-3.0159 3.0159" actuatorfrcrange="-12 12"/>
                    <geom type="capsule" fromto="0 0 -0.03 0 0 0.1" size="0.045" contype="0"
                          conaffinity="0" rgba="0.2 0.2 0.2 1"/>
                    <!-- Pen holder on the flange (d = 0.107 m): handle, pen, tip. About 0.3 kg. -->
                    <body name="pen" pos="0 0 0.107">
                      <inertial pos="0 0 0.07" mass="0.3" diaginertia="4.39e-4 4.39e-4 3.4e-5"/>
                      <geom name="handle" type="cylinder" fromto="0 0 0.03 0 0 0.09" size="0.015"
                            contype="0" conaffinity="0" rgba="0.8 0.5 0.2 1"/>
                      <geom name="pen_body" type="capsule" fromto="0 0 0.09 0 0 0.152" size="0.005"
                            contype="0" conaffinity="0" rgba="0.1 0.1 0.6 1"/>
                      <geom name="pen_tip" type="sphere" pos="0 0 0.1585" size="0.0015"
                            contype="1" conaffinity="0" condim="1" rgba="0 0 0 1"/>
                      <site name="handle" pos="0 0 0.06" size="0.004"/>
                      <site name="pen_tip" pos="0 0 0.16" size="0.002"/>
                      <site name="pen_tip_zone" pos="0 0 0.1585" size="0.004"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
