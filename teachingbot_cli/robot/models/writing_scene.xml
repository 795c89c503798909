<!--
  The writing scene: the FR3 with its pen (fr3_pen.xml) mounted at the world origin (its base
  frame), a table and a sheet of paper whose top surface is the workspace frame's z = 0.

  The body "workspace" is the workspace frame (origin at the centre of the 350 mm x 350 mm
  writing area, x to the writer's right, y away from the writer, z up). Its pose here is only a
  default: robot.scene places it from the protocol's [scene] workspace_xyz_m / workspace_yaw_deg,
  and sets the contact model, joint friction and gravity compensation from [scene] / [robot].

  Torques are commanded through one motor per joint (ctrl = joint torque, N m).
  The touch sensor reads the pen tip's normal contact force; the contact itself is the explicit
  pair "pen_on_paper". The paper geom is a 20 mm thick
  writing pad (its top is the paper surface), so that a hard landing cannot push the pen tip
  through it.
-->
<mujoco model="fr3_writing_scene">
  <include file="fr3_pen.xml"/>

  <option timestep="0.001" integrator="implicitfast" cone="pyramidal"/>

  <visual>
    <global offwidth="800" offheight="600"/>
  </visual>

  <worldbody>
    <light pos="0.4 0 1.5" dir="0 0 -1" directional="true"/>
    <body name="workspace" pos="0.5 0 0" quat="0.7071067811865476 0 0 0.7071067811865476">
      <site name="workspace" size="0.005" rgba="1 0 0 1"/>
      <geom name="paper" type="box" pos="0 0 -0.01" size="0.175 0.175 0.01"
            contype="0" conaffinity="0" condim="1" rgba="1 1 0.97 1"/>
      <geom name="table" type="box" pos="0 0 -0.0451" size="0.45 0.35 0.025"
            contype="0" conaffinity="0" rgba="0.55 0.4 0.3 1"/>
    </body>
  </worldbody>

  <!-- The one contact of the scene, pen tip on paper, as an explicit pair: MuJoCo then skips
       its broad phase over every body each step (~5 % of a step). The paper has no
       conaffinity, so the pair is not found a second time by the broad phase; robot.scene sets
       the pair's condim, friction and solref. -->
  <contact>
    <pair name="pen_on_paper" geom1="pen_tip" geom2="paper" condim="1"/>
  </contact>

  <actuator>
    <motor name="fr3_joint1" joint="fr3_joint1" ctrlrange="-87 87"/>
    <motor name="fr3_joint2" joint="fr3_joint2" ctrlrange="-87 87"/>
    <motor name="fr3_joint3" joint="fr3_joint3" ctrlrange="-87 87"/>
    <motor name="fr3_joint4" joint="fr3_joint4" ctrlrange="-87 87"/>
    <motor name="fr3_joint5" joint="fr3_joint5" ctrlrange="-12 12"/>
    <motor name="fr3_joint6" joint="fr3_joint6" ctrlrange="-12 12"/>
    <motor name="fr3_joint7" joint="fr3_joint7" ctrlrange="-12 12"/>
  </actuator>

  <sensor>
    <touch name="pen_touch" site="pen_tip_zone"/>
  </sensor>
</mujoco>
