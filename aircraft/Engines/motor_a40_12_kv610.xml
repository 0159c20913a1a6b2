<?xml version="1.0"?>
<!--
  Hacker A40-12 KV610 brushless motor of the Skywalker X8 on a 4S battery, after the
  flight-identified propulsion model of Loew-Hansen et al. 2025 (facts sheet section 2.3):
  KE 0.0157 V s/rad (Kv ~ 608 rpm/V, 610 nominal), winding resistance 0.017 ohm, nominal battery
  15.8 V. The paper's motor model has no no-load current; JSBSim's brushless_dc_motor requires one,
  so a small 0.5 A is used (it lowers shaft torque by I0/Kv, about 1 % at cruise current).
  JSBSim's BLDC has no current limit (facts sheet 6.4).
-->
<brushless_dc_motor name="motor_a40_12_kv610">
  <maxvolts> 15.8 </maxvolts>
  <velocityconstant> 610 </velocityconstant>
  <coilresistance> 0.017 </coilresistance>
  <noloadcurrent> 0.5 </noloadcurrent>
</brushless_dc_motor>
