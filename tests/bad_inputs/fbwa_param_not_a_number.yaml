# expect: autopilot.params.PTCH_LIM_MAX_DEG | expected a number
name: bad_fbwa
duration_s: 2
plant: jsbsim
rates_hz: {physics: 120, control: 10}
autopilot:
  params:
    ROLL_LIMIT_DEG: 30
    PTCH_LIM_MAX_DEG: twenty
leader:
  kind: virtual
  path: {type: circle, radius_m: 300, speed_mps: 18, altitude_m: 100}
agents:
  - id: uav1
    offset_m: [0, 20, 0]
    alpha: 20
    initial: {position_m: [-30, -330, -100], speed_mps: 18, heading_deg: 10}
  - id: uav2
    offset_m: [-20, 40, 0]
    initial: {position_m: [-80, -360, -100], speed_mps: 18}
formation:
  edges: [[uav1, uav2]]
  beta: 20
