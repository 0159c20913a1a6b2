# expect: middle_loop | plant: jsbsim
name: bad_middle_loop
duration_s: 2
plant: unicycle
middle_loop: tecs            # the TECS flies aircraft: it needs throttle and pitch
rates_hz: {physics: 100, control: 10}
leader:
  kind: virtual
  path: {type: circle, radius_m: 300, speed_mps: 15, altitude_m: 100}
agents:
  - id: uav1
    offset_m: [0, 20, 0]
    alpha: 20
    initial: {position_m: [-30, -330, -100], speed_mps: 14, heading_deg: 10}
  - id: uav2
    offset_m: [-20, 40, 0]
    initial: {position_m: [-80, -360, -100], speed_mps: 16}
formation:
  edges: [[uav1, uav2]]
  beta: 20
