# Two Skywalker X8s (JSBSim, Løw-Hansen 2025 model) under FBWA and the Sec. VI middle loop, in the
# paper's formation (Sec. VII offsets and gains) behind a virtual leader flying a rounded
# rectangle at 18 m/s, 100 m above the field. Ideal sensing and instant links; no wind yet.
# The followers start 40-80 m from their slots on other headings, as when formation control is
# engaged after launch.
name: x8_virtual_rectangle
description: Two X8 followers behind a virtual rectangle leader, paper gains, ideal environment
seed: 1
duration_s: 300
plant: jsbsim
dimension: 3
rates_hz: {physics: 120, autopilot: 60, control: 10}
origin: {lat_deg: 38.05, lon_deg: -84.60, alt_m: 300}
leader:
  kind: virtual
  path: {type: rectangle, length_m: 800, width_m: 400, corner_radius_m: 80, altitude_m: 100,
         speed_mps: 18}
agents:
  - id: uav1
    aircraft: skywalker_x8
    offset_m: [-10, 10, 20]
    initial: {position_m: [-380, -150, -90], speed_mps: 18, heading_deg: 30}
    alpha: [105, 105, 31.5]
  - id: uav2
    aircraft: skywalker_x8
    offset_m: [-10, -10, -20]
    initial: {position_m: [-340, -250, -110], speed_mps: 18, heading_deg: -20}
    alpha: [105, 105, 31.5]
formation:
  edges: [[uav1, uav2]]
  beta: [50, 50, 15]
  gamma: 1.0
  eta: 0.0003
  nu1: 250000
  nu2: 1
  speed_model: {f_per_s: -0.4, g_per_s: 0.4}
metrics: {convergence_threshold_m: 10, steady_after_s: 60}
