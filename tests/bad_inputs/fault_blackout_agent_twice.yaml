# expect: faults[0].between | names an agent twice
name: bad_faults
duration_s: 20
plant: jsbsim
rates_hz: {physics: 120, control: 10}
leader:
  kind: virtual
  path: {type: circle, radius_m: 300, altitude_m: 100, speed_mps: 18}
agents:
  - id: uav1
    offset_m: [-10, 10, 0]
    alpha: 105
    initial: {position_m: [-30, -330, -100], speed_mps: 18}
  - id: uav2
    offset_m: [-10, -10, 0]
    alpha: 105
    initial: {position_m: [-60, -350, -100], speed_mps: 18}
formation:
  edges: [[uav1, uav2]]
  beta: 50
environment:
  gps: {position_sigma_m: 1.5}
  network: {latency_ms: 20}
faults:
  - {kind: link_blackout, between: [uav1, uav1], start_s: 5, end_s: 6}
