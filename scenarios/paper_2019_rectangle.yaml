# The flight experiment of Heintz & Hoagg, Sec. VII: two X8 followers in formation behind an X8
# leader that flies a rectangle under its own L1 guidance, m = 3, d_1 = [-10, 10, 20] m,
# d_2 = [-10, -10, -20] m, alpha_i = diag(105, 105, 31.5), beta_12 = diag(50, 50, 15), gamma = 1,
# eta = 0.0003, nu1 = 250000, nu2 = 1, T_s = 0.1 s, no speed limits, 600 s (about four laps).
# Formation control engages with the followers 40-80 m from their slots on other headings.
# The environment resembles the flight's: 2 m/s from the south-west with light turbulence (one
# coherent field the three aircraft fly through), u-blox-class GNSS on every aircraft (the law
# sees the estimates, never the truth), pitot noise, and the state broadcast at 10 Hz as MAVLink
# over a WiFi-like link (20 ms + 5 ms mean jitter, 3 % loss in bursts of 2). With
# `--set environment.gps=null --set environment.network=null --set environment.airspeed=null`
# the sensing is ideal and the links instant (the wind stays).
#
# Where each value comes from, marked on its line:
#   [paper]    stated in the paper's Sec. VII (the experiment) or Sec. V-VI (the platform)
#   [project]  the paper gives none: the project's choice, said why in docs/scenarios.md
#   [sourced]  a published figure for this class of hardware, cited in docs/scenarios.md
name: paper_2019_rectangle
description: Sec. VII flight experiment, X8 leader on a rectangle, two X8 followers
seed: 1                     # [project]
duration_s: 600             # [project] about four laps of the rectangle
plant: jsbsim               # [paper] Skywalker X8 airframes (Sec. V), here as JSBSim models
dimension: 3                # [paper] m = 3
# physics 120 Hz, FBWA attitude loops 60 Hz, GNSS 5 Hz: [project]; control 10 Hz: [paper]
# T_s = 0.1 s; network 10 Hz: [paper] the Raspberry Pi broadcasts at about 10 Hz (Sec. V)
rates_hz: {physics: 120, autopilot: 60, control: 10, gps: 5, network: 10}
origin: {lat_deg: 38.05, lon_deg: -84.60, alt_m: 300}  # [paper] the Lexington, KY field (Sec. VII)
leader:
  kind: aircraft            # [paper] a third X8 under its own guidance
  aircraft: skywalker_x8
  # [paper] a rectangle (Fig. 2); its size, height and speed: [project] (the paper gives none)
  path: {type: rectangle, length_m: 800, width_m: 400, altitude_m: 100, speed_mps: 18}
agents:
  - id: uav1
    aircraft: skywalker_x8
    offset_m: [-10, 10, 20]     # [paper] d_1
    initial: {position_m: [-380, -150, -90], speed_mps: 18, heading_deg: 30}  # [project]
    alpha: [105, 105, 31.5]     # [paper] alpha_1
  - id: uav2
    aircraft: skywalker_x8
    offset_m: [-10, -10, -20]   # [paper] d_2
    initial: {position_m: [-340, -250, -110], speed_mps: 18, heading_deg: -20}  # [project]
    alpha: [105, 105, 31.5]     # [paper] alpha_2
formation:
  edges: [[uav1, uav2]]       # [paper] n = 2, each agent the other's neighbour
  beta: [50, 50, 15]          # [paper] beta_12 = beta_21
  gamma: 1.0                  # [paper]
  eta: 0.0003                 # [paper]; no effect on aircraft runs (docs/scenarios.md, eta)
  nu1: 250000                 # [paper]
  nu2: 1                      # [paper]
  speed_model: {f_per_s: -0.4, g_per_s: 0.4}  # [paper] f_i = -0.4 s_i, g_i = 0.4
environment:
  # [paper] about 2 m/s from the south-west; the turbulence level: [project]
  wind: {speed_mps: 2, from_deg: 225, turbulence: light}
  # [sourced] a u-blox M8-class receiver (docs/scenarios.md, environment.gps)
  gps: {position_sigma_m: 1.5, vertical_sigma_m: 3.0, correlation_time_s: 300, latency_ms: 120}
  airspeed: {sigma_pa: 1.5, offset_sigma_pa: 1.0}  # [sourced] a digital pitot (docs/scenarios.md)
  # [paper] WiFi (Sec. V); latency, jitter and loss: [project] (the paper gives none)
  network: {latency_ms: 20, jitter_ms: 5, loss: 0.03, burst: 2}
metrics:
  convergence_threshold_m: 10   # [project]
  steady_after_s: 60            # [project]
  # [paper] "by t = 40 s, the UAVs have achieved the formation" (Sec. VII): the RMS from then on
  # does not depend on the initial conditions, which the paper does not give (README, "RMS")
  windows: {from_40s: [40, null]}
