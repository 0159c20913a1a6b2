# The paper's formation law and Sec. VII gains on the ideal extended unicycle (1)-(3) in R^3 (NED).
# Two agents behind a virtual leader flying a rounded rectangle at 18 m/s, 100 m up; the agents
# start 40-80 m from their slots on other headings, as when formation control is engaged in the
# flight experiment. The plant is the model the law was designed for, so the error should vanish.
name: unicycle_m3
description: Paper gains (Sec. VII) on the ideal unicycle, m = 3, rectangle leader
seed: 1
duration_s: 600
plant: unicycle
dimension: 3
rates_hz: {physics: 120, control: 10}
leader:
  kind: virtual
  path: {type: rectangle, length_m: 800, width_m: 400, corner_radius_m: 80, altitude_m: 100,
         speed_mps: 18}
agents:
  - id: uav1
    offset_m: [-10, 10, 20]          # d_1 in B_g: 10 m behind, 10 m right, 20 m below
    initial: {position_m: [-400, -170, -60], speed_mps: 16, heading_deg: 30}
    alpha: [105, 105, 31.5]
  - id: uav2
    offset_m: [-10, -10, -20]        # d_2: 10 m behind, 10 m left, 20 m above
    initial: {position_m: [-330, -245, -135], speed_mps: 20, heading_deg: -20}
    alpha: [105, 105, 31.5]
formation:
  edges: [[uav1, uav2]]
  beta: [50, 50, 15]
  gamma: 1.0
  eta: 0.0003
  nu1: 250000
  nu2: 1
  speed_model: {f_per_s: -0.4, g_per_s: 0.4}   # Sec. VII: s_dot = -0.4 s + 0.4 u
metrics: {convergence_threshold_m: 10, steady_after_s: 60}
