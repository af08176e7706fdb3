<!-- crazyflie21: a Crazyflie 2.1 identified from real flights by scripts/identify.py (mujoco.sysid).
     Written by mjquad 0.3.0.dev0; command: identify.py - -flights /work/shared/data/nanobench/flights/B2_circle_medium_rep1.csv /work/shared/data/nanobench/flights/B3_figure8_fast_rep1.csv /work/shared/data/nanobench/flights/B2_circle_slow_rep1.csv - -out /tmp/fd_ident2/crazyflie21.xml - -stride 2.0 - -max-iters 20
     Started from assets/crazyflie21_literature.xml; mass 0.027 kg kept (the flights see thrust over mass only).
     Training flights (3): B2_circle_medium_rep1, B3_figure8_fast_rep1, B2_circle_slow_rep1
     Identified (value +- 95 % confidence half-width; the JSON beside this file has every number):
       thrust_a = 0.1923 +- 0.019 N
       thrust_b = -0.1099 +- 0.02592 N
       thrust_c = 0.0482 +- inf N
       thrust_gamma = 0.934 +- 0.013 1
       motor_tau = 0.03894 +- 0.004424 s
       delay = 0.004 +- 0.002269 s
       imu_bias_z = -0.1785 +- inf m/s^2
       gain_m2 = 1.025 +- 0.01723 1
       gain_m3 = 1.057 +- 0.0165 1
       gain_m4 = 0.9 +- 0.01519 1 (at its bound)
       Ixx = 2.486e-05 +- 9.558e-07 kg m^2 (at its bound)
       Iyy = 2.498e-05 +- 6.725e-07 kg m^2 (at its bound)
       yaw_coefficient = 0.002982 +- 0.001659 m (at its bound)
     Conventions as the starting model's (README "Fly your own MJCF"; mjquad.vehicle.thrustmap): ctrl = thrust
     in N on sites m1..m4; the numeric mjquad_thrust_map maps the logged PWM and battery voltage to it:
     v_ref gamma a b c g1 g2 g3 g4, x = PWM/65535 (Vbat/v_ref)^gamma, T_i = g_i (a x^2 + b x + c) N; motor lag
     dynprm[0] (filterexact), transport delay = the actuator delay (MuJoCo's history buffer). -->
<mujoco model="crazyflie21">
  <compiler angle="radian"/>

  <option integrator="implicitfast"/>

  <worldbody>
    <body name="cf" pos="0 0 1">
      <inertial pos="0 0 0" mass="0.027" diaginertia="2.48576e-05 2.49834e-05 2.92617e-05"/>
      <joint name="root" type="free"/>
      <geom name="frame" size="0.016 0.016 0.004" type="box" contype="0" conaffinity="0" rgba="0.15 0.15 0.15 1" mass="0"/>
      <geom name="arm13" size="0.003 0.0459619" quat="0.707107 0.5 0.5 0" type="capsule" contype="0" conaffinity="0" rgba="0.2 0.2 0.2 1" mass="0"/>
      <geom name="arm24" size="0.003 0.0459619" quat="0.707107 0.5 -0.5 0" type="capsule" contype="0" conaffinity="0" rgba="0.2 0.2 0.2 1" mass="0"/>
      <geom name="prop1" size="0.0225 0.0008" pos="0.0325 -0.0325 0.006" type="cylinder" contype="0" conaffinity="0" rgba="0.8 0.2 0.2 0.5" mass="0"/>
      <geom name="prop2" size="0.0225 0.0008" pos="-0.0325 -0.0325 0.006" type="cylinder" contype="0" conaffinity="0" rgba="0.8 0.8 0.8 0.5" mass="0"/>
      <geom name="prop3" size="0.0225 0.0008" pos="-0.0325 0.0325 0.006" type="cylinder" contype="0" conaffinity="0" rgba="0.8 0.8 0.8 0.5" mass="0"/>
      <geom name="prop4" size="0.0225 0.0008" pos="0.0325 0.0325 0.006" type="cylinder" contype="0" conaffinity="0" rgba="0.8 0.2 0.2 0.5" mass="0"/>
      <site name="imu"/>
      <site name="m1" pos="0.0325 -0.0325 0"/>
      <site name="m2" pos="-0.0325 -0.0325 0"/>
      <site name="m3" pos="-0.0325 0.0325 0"/>
      <site name="m4" pos="0.0325 0.0325 0"/>
    </body>
  </worldbody>

  <actuator>
    <general name="m1" site="m1" nsample="5" interp="linear" delay="0.00400013" ctrlrange="0 0.137995" gear="0 0 1 0 0 -0.00298228" dyntype="filterexact" dynprm="0.0389355"/>
    <general name="m2" site="m2" nsample="5" interp="linear" delay="0.00400013" ctrlrange="0 0.137995" gear="0 0 1 0 0 0.00298228" dyntype="filterexact" dynprm="0.0389355"/>
    <general name="m3" site="m3" nsample="5" interp="linear" delay="0.00400013" ctrlrange="0 0.137995" gear="0 0 1 0 0 -0.00298228" dyntype="filterexact" dynprm="0.0389355"/>
    <general name="m4" site="m4" nsample="5" interp="linear" delay="0.00400013" ctrlrange="0 0.137995" gear="0 0 1 0 0 0.00298228" dyntype="filterexact" dynprm="0.0389355"/>
  </actuator>

  <sensor>
    <accelerometer site="imu" name="imu_acc"/>
    <gyro site="imu" name="imu_gyro"/>
  </sensor>

  <custom>
    <numeric name="mjquad_thrust_map" size="9" data="4.2 0.93398 0.192311 -0.109948 0.0481978 1.0178 1.02527 1.05693 0.9"/>
  </custom>
</mujoco>
