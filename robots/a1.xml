<mujoco model="unitree_a1">
  <!-- Unitree A1 for sdax, written by hand from the Isaac Gym URDF numbers that the SDAX paper trained on
       (masses, centres of mass and full inertia tensors), with primitive collision shapes only.
       Joint order (qpos[7:], qvel[6:], ctrl): FR, FL, RR, RL legs; hip (abduction, x), thigh (y), calf (knee, y).
       Actuators are PD position servos: tau = kp (q_target - q) - kv qdot, kp 50, kv 1, clamped to +-25 N m. -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="implicitfast" cone="pyramidal" iterations="4" ls_iterations="8">
    <flag eulerdamp="disable"/>
  </option>
  <default>
    <default class="a1">
      <joint armature="0.01" damping="0" frictionloss="0"/>
      <geom contype="2" conaffinity="1" condim="3" friction="1.0 0.005 0.0001" group="3"/>
      <position kp="50" kv="1" forcerange="-25 25" ctrllimited="false"/>
      <default class="abduction"><joint axis="1 0 0" range="-0.802851 0.802851"/></default>
      <default class="thigh"><joint axis="0 1 0" range="-1.0472 4.18879"/></default>
      <default class="calf"><joint axis="0 1 0" range="-2.69653 -0.916298"/></default>
      <default class="foot"><geom type="sphere" size="0.02" priority="1" friction="1.0 0.005 0.0001"/></default>
    </default>
  </default>
  <worldbody>
    <body name="trunk" pos="0 0 0.32" childclass="a1">
      <freejoint name="root"/>
      <inertial pos="0.012731 0.002186 0.000515" mass="4.713" fullinertia="0.01683993 0.056579028 0.064713601 8.3902e-05 0.000597679 2.5134e-05"/>
      <geom name="trunk_box" type="box" size="0.1335 0.097 0.057" rgba="0.2 0.2 0.25 1" group="1"/>
      <site name="imu" pos="0 0 0"/>
      <body name="imu_link">
        <inertial pos="0 0 0" mass="0.001" diaginertia="0.0001 0.0001 0.0001"/>
        <geom name="imu_box" type="box" pos="0.25 0 0" size="0.03 0.075 0.05" rgba="0.3 0.3 0.35 1" group="1"/>
      </body>
      <body name="FR_hip" pos="0.183 -0.047 0">
        <inertial pos="-0.003311 -0.000635 3.1e-05" mass="0.696" fullinertia="0.000469246 0.00080749 0.000552929 9.409e-06 -3.42e-07 4.66e-07"/>
        <joint name="FR_hip_joint" class="abduction"/>
        <body name="FR_thigh" pos="0 -0.08505 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013" fullinertia="0.005529065 0.005139339 0.001367788 -4.825e-06 0.000343869 -2.2448e-05"/>
          <joint name="FR_thigh_joint" class="thigh"/>
          <geom name="FR_thigh_geom" type="capsule" fromto="0 0 -0.03 0 0 -0.17" size="0.017" rgba="0.55 0.55 0.6 1" group="1"/>
          <body name="FR_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166" fullinertia="0.002997972 0.003014022 3.2426e-05 0 -0.000141163 0"/>
            <joint name="FR_calf_joint" class="calf"/>
            <geom name="FR_calf_geom" type="capsule" fromto="0 0 -0.02 0 0 -0.17" size="0.01" rgba="0.55 0.55 0.6 1" group="1"/>
            <body name="FR_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom name="FR_foot_geom" class="foot" rgba="0.1 0.1 0.1 1" group="1"/>
            </body>
          </body>
        </body>
      </body>
      <body name="FL_hip" pos="0.183 0.047 0">
        <inertial pos="-0.003311 0.000635 3.1e-05" mass="0.696" fullinertia="0.000469246 0.00080749 0.000552929 -9.409e-06 -3.42e-07 -4.66e-07"/>
        <joint name="FL_hip_joint" class="abduction"/>
        <body name="FL_thigh" pos="0 0.08505 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013" fullinertia="0.005529065 0.005139339 0.001367788 4.825e-06 0.000343869 2.2448e-05"/>
          <joint name="FL_thigh_joint" class="thigh"/>
          <geom name="FL_thigh_geom" type="capsule" fromto="0 0 -0.03 0 0 -0.17" size="0.017" rgba="0.55 0.55 0.6 1" group="1"/>
          <body name="FL_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166" fullinertia="0.002997972 0.003014022 3.2426e-05 0 -0.000141163 0"/>
            <joint name="FL_calf_joint" class="calf"/>
            <geom name="FL_calf_geom" type="capsule" fromto="0 0 -0.02 0 0 -0.17" size="0.01" rgba="0.55 0.55 0.6 1" group="1"/>
            <body name="FL_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom name="FL_foot_geom" class="foot" rgba="0.1 0.1 0.1 1" group="1"/>
            </body>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.183 -0.047 0">
        <inertial pos="0.003311 -0.000635 3.1e-05" mass="0.696" fullinertia="0.000469246 0.00080749 0.000552929 -9.409e-06 3.42e-07 4.66e-07"/>
        <joint name="RR_hip_joint" class="abduction"/>
        <body name="RR_thigh" pos="0 -0.08505 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013" fullinertia="0.005529065 0.005139339 0.001367788 -4.825e-06 0.000343869 -2.2448e-05"/>
          <joint name="RR_thigh_joint" class="thigh"/>
          <geom name="RR_thigh_geom" type="capsule" fromto="0 0 -0.03 0 0 -0.17" size="0.017" rgba="0.55 0.55 0.6 1" group="1"/>
          <body name="RR_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166" fullinertia="0.002997972 0.003014022 3.2426e-05 0 -0.000141163 0"/>
            <joint name="RR_calf_joint" class="calf"/>
            <geom name="RR_calf_geom" type="capsule" fromto="0 0 -0.02 0 0 -0.17" size="0.01" rgba="0.55 0.55 0.6 1" group="1"/>
            <body name="RR_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom name="RR_foot_geom" class="foot" rgba="0.1 0.1 0.1 1" group="1"/>
            </body>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.183 0.047 0">
        <inertial pos="0.003311 0.000635 3.1e-05" mass="0.696" fullinertia="0.000469246 0.00080749 0.000552929 9.409e-06 3.42e-07 -4.66e-07"/>
        <joint name="RL_hip_joint" class="abduction"/>
        <body name="RL_thigh" pos="0 0.08505 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013" fullinertia="0.005529065 0.005139339 0.001367788 4.825e-06 0.000343869 2.2448e-05"/>
          <joint name="RL_thigh_joint" class="thigh"/>
          <geom name="RL_thigh_geom" type="capsule" fromto="0 0 -0.03 0 0 -0.17" size="0.017" rgba="0.55 0.55 0.6 1" group="1"/>
          <body name="RL_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166" fullinertia="0.002997972 0.003014022 3.2426e-05 0 -0.000141163 0"/>
            <joint name="RL_calf_joint" class="calf"/>
            <geom name="RL_calf_geom" type="capsule" fromto="0 0 -0.02 0 0 -0.17" size="0.01" rgba="0.55 0.55 0.6 1" group="1"/>
            <body name="RL_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom name="RL_foot_geom" class="foot" rgba="0.1 0.1 0.1 1" group="1"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="FR_hip" joint="FR_hip_joint" class="a1"/>
    <position name="FR_thigh" joint="FR_thigh_joint" class="a1"/>
    <position name="FR_calf" joint="FR_calf_joint" class="a1"/>
    <position name="FL_hip" joint="FL_hip_joint" class="a1"/>
    <position name="FL_thigh" joint="FL_thigh_joint" class="a1"/>
    <position name="FL_calf" joint="FL_calf_joint" class="a1"/>
    <position name="RR_hip" joint="RR_hip_joint" class="a1"/>
    <position name="RR_thigh" joint="RR_thigh_joint" class="a1"/>
    <position name="RR_calf" joint="RR_calf_joint" class="a1"/>
    <position name="RL_hip" joint="RL_hip_joint" class="a1"/>
    <position name="RL_thigh" joint="RL_thigh_joint" class="a1"/>
    <position name="RL_calf" joint="RL_calf_joint" class="a1"/>
  </actuator>
</mujoco>
