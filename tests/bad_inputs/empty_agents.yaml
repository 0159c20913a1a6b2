# expect: agents | at least 1
name: bad_base
duration_s: 2
plant: unicycle
dimension: 2
rates_hz: {physics: 100, control: 10}
leader:
  kind: virtual
  path: {type: circle, radius_m: 300, speed_mps: 15}
agents: []
formation:
  beta: 20
  gamma: 1.0
  eta: 0.003
