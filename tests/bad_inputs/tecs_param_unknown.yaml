# expect: tecs.TECS_SPDWGHT | unknown field
name: bad_tecs
duration_s: 2
plant: jsbsim
rates_hz: {physics: 120, control: 10}
middle_loop: tecs
tecs: {TECS_SPDWGHT: 1.0}    # ArduPlane's name is TECS_SPDWEIGHT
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
