# Regression case (testbed regress): X8s behind a virtual circle with speed limits close to the
# slot speeds, so the barrier (10)-(12) binds while they catch up.
# Made from scenarios/x8_virtual_circle.yaml with agents.uav1.speed_limits_mps=[16, 23], agents.uav2.speed_limits_mps=[13.5, 20], duration_s=300.
# uav2's upper limit was 19 m/s until session 4: that case is knife-edge. The barrier drives u
# down, the airspeed demand sits at ARSPD_FBW_MIN while the pitch loop holds the flight path
# (the Sec. VI middle loop has no energy management), and whether uav2 stalls (9 m/s, crash at
# about 30 s) depended on the FBWA's timing: only the Python FBWA at exactly 60 Hz survived;
# at 40 or 120 Hz, or in JSBSim, it crashed. At 20 m/s the six variants (Python or JSBSim FBWA,
# 40/60/120 Hz) all complete within 0.03 m RMS of each other, with the barrier still binding
# (about 110 control steps at a limit).
name: tight_speed_limits
description: X8s behind a virtual circle with speed limits close to the slot speeds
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
  speed_limits_mps: [13.5, 20.0]
formation:
  edges:
  - [uav1, uav2]
  beta: [50, 50, 15]
  gamma: 1.0
  eta: 0.0003
  nu1: 250000
  nu2: 1
  speed_model: {f_per_s: -0.4, g_per_s: 0.4}
metrics: {convergence_threshold_m: 10, steady_after_s: 60}
