# The paper's flight (paper_2019_rectangle: every environment model on) with faults injected one
# after another, each once the formation has settled from the one before: a GNSS outage of uav1,
# the uav1-uav2 link down, the leader's packets lost for 10 s, uav1's left elevon stuck for 3 s,
# uav1's motor off for 5 s and a severe 1-cosine gust. `testbed run paper_2019_faults` then
# `testbed plot runs/paper_2019_faults`: the error-norm figure shades each fault's window and the
# summary's `faults` list gives each one's peak error and recovery time.
name: paper_2019_faults
description: The paper flight with GNSS, link, leader-link, elevon, motor and gust faults
seed: 1
duration_s: 480
plant: jsbsim
dimension: 3
rates_hz: {physics: 120, autopilot: 60, control: 10, gps: 5, network: 10}
origin: {lat_deg: 38.05, lon_deg: -84.60, alt_m: 300}
leader:
  kind: aircraft
  aircraft: skywalker_x8
  path: {type: rectangle, length_m: 800, width_m: 400, altitude_m: 100, speed_mps: 18}
agents:
  - id: uav1
    aircraft: skywalker_x8
    offset_m: [-10, 10, 20]
    initial: {position_m: [-380, -150, -90], speed_mps: 18, heading_deg: 30}
    alpha: [105, 105, 31.5]
  - id: uav2
    aircraft: skywalker_x8
    offset_m: [-10, -10, -20]
    initial: {position_m: [-340, -250, -110], speed_mps: 18, heading_deg: -20}
    alpha: [105, 105, 31.5]
formation:
  edges: [[uav1, uav2]]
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
metrics: {convergence_threshold_m: 10, steady_after_s: 60}
faults:
  - {kind: gps_outage, agents: [uav1], start_s: 60, end_s: 80}
  - {kind: link_blackout, between: [uav1, uav2], start_s: 120, end_s: 140}
  - {kind: leader_link_loss, start_s: 180, end_s: 190}
  - {kind: elevon_stuck, agents: [uav1], side: left, start_s: 250, end_s: 253}
  - {kind: motor_failure, agents: [uav1], start_s: 310, end_s: 315}
  - {kind: gust, speed_mps: 10, from_deg: 270, down_mps: -4, start_s: 400, end_s: 406}
