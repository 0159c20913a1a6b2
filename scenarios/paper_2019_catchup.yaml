# The flight experiment of Heintz & Hoagg, Sec. VII: two X8 followers in formation behind an X8
# leader that flies a rectangle under its own L1 guidance, m = 3, d_1 = [-10, 10, 20] m,
# d_2 = [-10, -10, -20] m, alpha_i = diag(105, 105, 31.5), beta_12 = diag(50, 50, 15), gamma = 1,
# eta = 0.0003, nu1 = 250000, nu2 = 1, T_s = 0.1 s, no speed limits, 600 s (about four laps).
# Here the followers engage about 300 m behind their slots: the catch-up of the formation law.
# Not yet here (later issues): the 2 m/s south-westerly wind, GPS noise and the 10 Hz radio link;
# sensing is ideal and links are instant.
name: paper_2019_catchup
description: Sec. VII formation, followers engage 300 m from their slots
seed: 1
duration_s: 600
plant: jsbsim
dimension: 3
rates_hz: {physics: 120, autopilot: 60, control: 10}
origin: {lat_deg: 38.05, lon_deg: -84.60, alt_m: 300}
leader:
  kind: aircraft
  aircraft: skywalker_x8
  path: {type: rectangle, length_m: 800, width_m: 400, altitude_m: 100, speed_mps: 18}
agents:
  - id: uav1
    aircraft: skywalker_x8
    offset_m: [-10, 10, 20]
    initial: {position_m: [-650, -300, -90], speed_mps: 18, heading_deg: 60}
    alpha: [105, 105, 31.5]
  - id: uav2
    aircraft: skywalker_x8
    offset_m: [-10, -10, -20]
    initial: {position_m: [-620, -420, -110], speed_mps: 18, heading_deg: 20}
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
