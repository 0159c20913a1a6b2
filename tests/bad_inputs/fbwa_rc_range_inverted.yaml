# expect: autopilot.params.RC_MAX_US | must exceed RC_TRIM_US
name: bad_fbwa
duration_s: 2
plant: jsbsim
rates_hz: {physics: 120, control: 10}
autopilot:
  params: {RC_TRIM_US: 1500, RC_MAX_US: 1400}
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
