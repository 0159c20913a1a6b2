# Regression case (testbed regress): tight_speed_limits with uav2's original upper limit of
# 19 m/s, under the TECS middle loop (docs/tecs.md). The Sec. VI loop flies this case only
# on a knife edge (see tight_speed_limits.yaml: the airspeed demand sits at ARSPD_FBW_MIN while
# the pitch loop holds the flight path, and uav2 stalls unless the FBWA runs in Python at
# exactly 60 Hz). Under the TECS the 300 s complete with every airspeed above ARSPD_FBW_MIN,
# but the formation does not hold (RMS of |zeta| about 63 and 80 m): the speed overshoots a
# limit during the catch-up, s_d leaves S_i, (A1) fails and the barrier then holds uav2 near its
# lower limit while it falls behind (docs/tecs.md section 5).
# Made from scenarios/x8_virtual_circle.yaml with agents.uav1.speed_limits_mps=[16, 23],
# agents.uav2.speed_limits_mps=[13.5, 19], duration_s=300, middle_loop=tecs.
name: tight_speed_limits_tecs
description: The tight speed limits with uav2 at [13.5, 19] m/s under the TECS middle loop
seed: 1
duration_s: 300
plant: jsbsim
dimension: 3
rates_hz: {physics: 120, autopilot: 60, control: 10}
origin: {lat_deg: 38.05, lon_deg: -84.6, alt_m: 300}
leader:
  kind: virtual
  path: {type: circle, radius_m: 300, speed_mps: 18, altitude_m: 100, clockwise: true}
agents:
- id: uav1
  offset_m: [-10, 10, 20]
  initial:
    position_m: [-60, -330, -90]
    speed_mps: 18
    heading_deg: 30
  alpha: [105, 105, 31.5]
  speed_limits_mps: [16.0, 23.0]
- id: uav2
  offset_m: [-10, -10, -20]
  initial:
    position_m: [-30, -250, -110]
    speed_mps: 18
    heading_deg: -20
  alpha: [105, 105, 31.5]
  speed_limits_mps: [13.5, 19.0]
formation:
  edges:
  - [uav1, uav2]
  beta: [50, 50, 15]
  gamma: 1.0
  eta: 0.0003
  nu1: 250000
  nu2: 1
  speed_model: {f_per_s: -0.4, g_per_s: 0.4}
middle_loop: tecs
metrics: {convergence_threshold_m: 10, steady_after_s: 60}
