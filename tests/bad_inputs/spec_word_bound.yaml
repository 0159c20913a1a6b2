# expect: specs[0] | <= needs a number as its bound
name: bad_base
duration_s: 2
plant: unicycle
dimension: 2
rates_hz: {physics: 100, control: 10}
leader:
  kind: virtual
  path: {type: circle, radius_m: 300, speed_mps: 15}
agents:
  - id: uav1
    offset_m: [0, 20]
    alpha: 20
    speed_limits_mps: [10, 20]
    initial: {position_m: [-30, -330], speed_mps: 14, heading_deg: 10}
  - id: uav2
    offset_m: [-20, 40]
    initial: {position_m: [-80, -360], speed_mps: 16}
  - id: uav3
    offset_m: [-20, 0]
    initial: {position_m: [-60, -250], speed_mps: 13}
formation:
  edges: [[uav1, uav2], [uav2, uav3]]
  beta: 20
  gamma: 1
  eta: 0.003
specs:
  - formation.rms_position_error_m <= small
