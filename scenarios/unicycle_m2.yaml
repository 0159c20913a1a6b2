# Five agents in the plane (m = 2) on a path graph uav1 - uav2 - uav3 - uav4 - uav5, behind a
# virtual leader on a circle. Only uav1 measures the leader's position (alpha > 0): the others
# reach their slots through the graph alone, as Theorem 1 allows with one alpha_l > 0.
name: unicycle_m2
description: Path graph of five planar agents, only uav1 with alpha > 0, circle leader
seed: 1
duration_s: 600
plant: unicycle
dimension: 2
rates_hz: {physics: 100, control: 10}
leader:
  kind: virtual
  path: {type: circle, radius_m: 300, speed_mps: 15, center_m: [0, 0], clockwise: true}
agents:
  - {id: uav1, offset_m: [0, 20],   alpha: 20,
     initial: {position_m: [-30, -330], speed_mps: 14, heading_deg: 10}}
  - {id: uav2, offset_m: [-20, 40], initial: {position_m: [-80, -360], speed_mps: 16, heading_deg: -15}}
  - {id: uav3, offset_m: [-40, 60], initial: {position_m: [-120, -300], speed_mps: 15, heading_deg: 40}}
  - {id: uav4, offset_m: [-20, 0],  initial: {position_m: [-60, -250], speed_mps: 13, heading_deg: 0}}
  - {id: uav5, offset_m: [-40, -20], initial: {position_m: [-150, -280], speed_mps: 17, heading_deg: 25}}
formation:
  edges: [[uav1, uav2], [uav2, uav3], [uav3, uav4], [uav4, uav5]]
  beta: 20
  gamma: 1.0
  eta: 0.003
  nu1: 2500
  nu2: 1
metrics: {convergence_threshold_m: 5, steady_after_s: 300}
