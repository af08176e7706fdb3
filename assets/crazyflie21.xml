<!-- crazyflie21: a Crazyflie 2.1 identified from real flights by scripts/identify.py (mujoco.sysid).
     Written by mjquad 0.3.0.dev0; command: identify.py - -model /tmp/s11_thrust/fit6/crazyflie21.xml - -stages thrust - -thrust-knobs thrust_a thrust_b thrust_gamma - -vicon-weight 1 - -max-iters 30 - -flights /work/shared/data/nanobench/flights/B2_circle_medium_rep3.csv /work/shared/data/nanobench/flights/B5_helix_medium_rep1.csv /work/shared/data/nanobench/flights/B2_circle_slow_rep1.csv /work/shared/data/nanobench/flights/B3_figure8_fast_rep1.csv /work/shared/data/nanobench/flights/B7_oval_medium_rep2.csv - -out /tmp/s11_thrust/fit7/crazyflie21.xml
     Started from /tmp/s11_thrust/fit6/crazyflie21.xml; mass 0.027 kg kept (the flights see thrust over mass only).
     Training flights (6): B2_circle_medium_rep3, B5_helix_medium_rep1, B2_circle_slow_rep1, B3_figure8_fast_rep1, B7_oval_medium_rep2, B2_circle_medium_rep1
     (this fit's: the first 5; the parameters kept from /tmp/s11_thrust/fit6/crazyflie21.xml were identified from B2_circle_medium_rep3, B5_helix_medium_rep1, B2_circle_slow_rep1, B3_figure8_fast_rep1, B7_oval_medium_rep2, B2_circle_medium_rep1)
     Identified (value +- 95 % confidence half-width; the JSON beside this file has every number):
       thrust_a = 0.07802 +- 0.001948 N
       thrust_b = -0.03478 +- 0.001443 N
       thrust_gamma = 0.6385 +- 0.007201 1
       imu_bias_z = 0.01903 +- 0.006901 m/s^2
       thrust_c = 0.0482 N (kept from the starting model)
       motor_tau = 0.03894 s (kept from the starting model)
       delay = 0.004 s (kept from the starting model)
       gain_m2 = 1.004 1 (kept from the starting model)
       gain_m3 = 1.03 1 (kept from the starting model)
       gain_m4 = 0.9477 1 (kept from the starting model)
       Ixx = 2.486e-05 kg m^2 (kept from the starting model)
       Iyy = 2.498e-05 kg m^2 (kept from the starting model)
       yaw_coefficient = 0.002982 m (kept from the starting model)
     Conventions as the starting model's (docs/guide/airframes.md "Fly your own MJCF"; mjquad.vehicle.thrustmap): ctrl = thrust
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
    <general name="m1" site="m1" nsample="5" interp="linear" delay="0.00400013" ctrlrange="0 0.094191" gear="0 0 1 0 0 -0.00298228" dyntype="filterexact" dynprm="0.0389355"/>
    <general name="m2" site="m2" nsample="5" interp="linear" delay="0.00400013" ctrlrange="0 0.094191" gear="0 0 1 0 0 0.00298228" dyntype="filterexact" dynprm="0.0389355"/>
    <general name="m3" site="m3" nsample="5" interp="linear" delay="0.00400013" ctrlrange="0 0.094191" gear="0 0 1 0 0 -0.00298228" dyntype="filterexact" dynprm="0.0389355"/>
    <general name="m4" site="m4" nsample="5" interp="linear" delay="0.00400013" ctrlrange="0 0.094191" gear="0 0 1 0 0 0.00298228" dyntype="filterexact" dynprm="0.0389355"/>
  </actuator>

  <sensor>
    <accelerometer site="imu" name="imu_acc"/>
    <gyro site="imu" name="imu_gyro"/>
  </sensor>

  <custom>
    <numeric name="mjquad_thrust_map" size="9" data="4.2 0.638502 0.0780185 -0.0347847 0.0481978 1.01823 1.00393 1.03018 0.947667"/>
  </custom>
</mujoco>
