# Regression case (testbed regress): the Sec. VII flight (every environment model on, as
# paper_full_environment) with the TECS middle loop of docs/tecs.md instead of the Sec. VI one.
# Made from scenarios/paper_2019_rectangle.yaml with middle_loop=tecs.
name: paper_tecs
description: The Sec. VII flight with the TECS middle loop (middle_loop tecs).
seed: 1
duration_s: 600
plant: jsbsim
dimension: 3
rates_hz: {physics: 120, autopilot: 60, control: 10, gps: 5, network: 10}
origin: {lat_deg: 38.05, lon_deg: -84.6, alt_m: 300}
leader:
  kind: aircraft
  aircraft: skywalker_x8
  path: {type: rectangle, length_m: 800, width_m: 400, altitude_m: 100, speed_mps: 18}
agents:
- id: uav1
  aircraft: skywalker_x8
  offset_m: [-10, 10, 20]
  initial:
    position_m: [-380, -150, -90]
    speed_mps: 18
    heading_deg: 30
  alpha: [105, 105, 31.5]
- id: uav2
  aircraft: skywalker_x8
  offset_m: [-10, -10, -20]
  initial:
    position_m: [-340, -250, -110]
    speed_mps: 18
    heading_deg: -20
  alpha: [105, 105, 31.5]
formation:
  edges:
  - [uav1, uav2]
  beta: [50, 50, 15]
  gamma: 1.0
  eta: 0.0003
  nu1: 250000
  nu2: 1
  speed_model: {f_per_s: -0.4, g_per_s: 0.4}
environment:
  wind: {speed_mps: 2, from_deg: 225, turbulence: light}
  gps: {position_sigma_m: 1.5, vertical_sigma_m: 3.0, correlation_time_s: 300, latency_ms: 120}
  airspeed: {sigma_pa: 1.5, offset_sigma_pa: 1.0}
  network: {latency_ms: 20, jitter_ms: 5, loss: 0.03, burst: 2}
middle_loop: tecs
metrics: {convergence_threshold_m: 10, steady_after_s: 60}
