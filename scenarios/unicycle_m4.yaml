# The law in four dimensions (m = 4): three agents on a ring graph behind a virtual leader on a
# circle in the e1-e2 plane, with R_g a rotation in that plane. Nothing here is physical; it
# exercises the SO(m) kinematics (3) and the law for m > 3, as the paper's theory allows.
name: unicycle_m4
description: Ring of three agents in R^4, circle leader, SO(4) attitudes
seed: 1
duration_s: 400
plant: unicycle
dimension: 4
rates_hz: {physics: 100, control: 20}
leader:
  kind: virtual
  path: {type: circle, radius_m: 250, speed_mps: 16, altitude_m: 50}
agents:
  - {id: a1, offset_m: [-10, 10, 0, 5],  alpha: 15,
     initial: {position_m: [-40, -290, -30, 20], speed_mps: 15, heading_deg: 20, pitch_deg: 5}}
  - {id: a2, offset_m: [-10, -10, 0, -5], alpha: 15,
     initial: {position_m: [30, -200, -70, -10], speed_mps: 17, heading_deg: -10}}
  - {id: a3, offset_m: [-30, 0, 10, 0],
     initial: {position_m: [-70, -240, -50, 0], speed_mps: 14, heading_deg: 0, pitch_deg: -5}}
formation:
  edges: [[a1, a2], [a2, a3], [a3, a1]]
  beta: [10, 10, 10, 10]
  gamma: 1.0
  eta: 0.004
  nu1: 2500
  nu2: 1
metrics: {convergence_threshold_m: 5, steady_after_s: 200}
