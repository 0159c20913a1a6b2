# Run: testbed falsify paper_2019_rectangle --space scenarios/spaces/paper_link_wind.yaml --spec 'rms_position_error_steady_m <= 10' --budget 60 --workers 2 --out runs/falsify_paper
# The search space of issue 20 on the Sec. VII flight: one-way link latency 0-3 s, packet loss
# 0-90 % in Gilbert-Elliott bursts of 9-20 packets on average (0.9-2 s at 10 Hz; a mean burst of
# b packets allows a loss of at most b / (1 + b), so 0.9 needs b >= 9), and a steady wind of
# 0-10 m/s from any direction (the scenario's light turbulence stays). Add the run seed as an
# axis with `seed: {integer: [1, 1000]}`; the axis syntax is in README "Falsification".
name: paper_link_wind
description: Link latency 0-3 s, loss 0-0.9 in bursts, wind 0-10 m/s from any direction
space:
  environment.network.latency_ms: {uniform: [0, 3000]}
  environment.network.loss: {uniform: [0.0, 0.9]}
  environment.network.burst: {uniform: [9, 20]}
  environment.wind.speed_mps: {uniform: [0, 10]}
  environment.wind.from_deg: {uniform: [0, 360]}
