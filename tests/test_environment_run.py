"""The environment in the closed loop: zero environment = ideal run bit for bit, MAVLink costs
only its quantisation, packet counts and ages in the summary match the link configuration, and
each random component keeps its own stream."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from testbed.assembly.environment import environment_sensing
from testbed.build import load_and_build
from testbed.environment.sensing import GpsBlock
from testbed.run_dir import write_run_dir
from testbed.runner import run_built

ZERO = (
    "environment={wind: {speed_mps: 0, turbulence: none}, "
    "gps: {position_sigma_m: 0, vertical_sigma_m: 0, white_sigma_m: 0, velocity_sigma_mps: 0, "
    "vertical_velocity_sigma_mps: 0, latency_ms: 0}, "
    "airspeed: {sigma_pa: 0, offset_sigma_pa: 0}, "
    "network: {latency_ms: 0, jitter_ms: 0, loss: 0, message: exact}}"
)


def _run(tmp_path, name, overrides, duration_s=30.0):
    built = load_and_build("paper_2019_rectangle", overrides, duration_s=duration_s)
    out = run_built(built)
    path = write_run_dir(built, out, tmp_path / name)
    return pq.read_table(path / "timeseries.parquet"), json.loads(
        (path / "summary.json").read_text()
    )


@pytest.fixture(scope="module")
def ideal(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("ideal"), "ideal", ["environment={}"])  # none at all


def test_zero_environment_is_bit_identical_to_the_ideal_run(tmp_path, ideal):
    # Zero delay includes the sampling delay: fixes at the control rate, so each control step
    # reads a fix of that very tick (at 5 Hz it would dead-reckon every other step).
    table, summary = _run(tmp_path, "zero", [ZERO, "rates_hz.gps=10"])
    base, base_summary = ideal
    assert summary["status"] == base_summary["status"] == "completed"
    for name in base.column_names:  # the zero run has extra columns (ages, errors, wind)
        assert table.column(name).equals(base.column(name)), name
    assert np.all(table.column("estimate_error_m").to_numpy() == 0.0)
    assert np.all(table.column("wind_n_mps").to_numpy() == 0.0)


def test_mavlink_messages_cost_only_their_quantisation(tmp_path, ideal):
    mavlink = ZERO.replace("message: exact", "message: mavlink")
    table, _ = _run(tmp_path, "mavlink", [mavlink, "rates_hz.gps=10"])
    base, _ = ideal
    a = table.column("zeta_norm_m").to_numpy()
    b = base.column("zeta_norm_m").to_numpy()
    assert not np.array_equal(a, b)  # the bytes really are MAVLink: 1 cm, 1 cm/s steps
    assert np.max(np.abs(a - b)) < 0.1  # ... and that is all they change in 30 s


def test_summary_counts_packets_losses_and_ages(tmp_path):
    duration = 60.0
    # only a network, with independent (Bernoulli) loss: the standard error below assumes it
    net = "environment={network: {latency_ms: 150, jitter_ms: 0, loss: 0.3, burst: null}}"
    table, summary = _run(tmp_path, "lossy", [net], duration)
    nw = summary["network"]
    # 2 followers + the leader broadcast at 10 Hz; 4 directed links (edge both ways, leader to 2)
    assert nw["packets_broadcast"] == 3 * 10 * duration
    assert nw["links"] == 4 and nw["link_packets_sent"] == 4 * 10 * duration
    done = nw["link_packets_delivered"] + nw["link_packets_lost"]
    se = np.sqrt(0.3 * 0.7 / done)
    assert abs(nw["loss_fraction"] - 0.3) < 4 * se
    assert nw["delay_mean_ms"] == pytest.approx(150.0, abs=1e-9)  # 18 whole ticks at 120 Hz
    for row in summary["agents"]:
        assert row["packets_sent"] == 10 * duration
        assert 0 < row["packets_received"] < 2 * 10 * duration
    # A 150 ms link read every 100 ms: with no loss the newest arrived leader sample is 200 ms
    # old at each control step; a loss makes it 100 ms older; never younger than 200 ms.
    # the time series counts the packets sent to and received by each follower, cumulatively
    sent_to = table.column("packets_sent_to").to_numpy()[-2:]  # the last sample of each
    received = table.column("packets_received").to_numpy()[-2:]
    assert np.all(sent_to == 2 * 10 * duration)  # it hears the leader and the other follower
    assert np.all(received < sent_to) and np.all(received > 0.6 * sent_to)
    age = table.column("leader_age_s").to_numpy()
    late = table.column("time_s").to_numpy() > 1.0
    assert np.min(age[late]) == pytest.approx(0.2, abs=1e-9)
    assert np.all(np.isclose(np.mod(age[late] + 1e-9, 0.1), 0.0, atol=1e-6))


def _gps_draws(overrides):
    built = load_and_build("paper_2019_rectangle", overrides, duration_s=10.0)
    gps = next(b for b in environment_sensing(built, 12)[0] if isinstance(b, GpsBlock))
    rx = gps.receiver
    zero = np.zeros((rx.n_agents, 3))
    for tick in range(0, 10 * rx.period_ticks, rx.period_ticks):
        rx.measure(tick, zero, zero)
    return rx.latest(10 * rx.period_ticks + rx.latency_ticks).position


def test_each_random_component_keeps_its_own_stream():
    base = ["environment={gps: {}, wind: {speed_mps: 2, turbulence: light}}"]
    a = _gps_draws(base)
    assert np.all(a != 0.0)
    assert np.array_equal(a, _gps_draws([*base, "environment.seeds.wind=99"]))
    assert not np.array_equal(a, _gps_draws([*base, "environment.seeds.gps=99"]))
    assert not np.array_equal(a, _gps_draws([*base, "seed=2"]))


def test_wind_direction_shear_and_gust_reach_jsbsim():
    """A wind FROM the north (0 deg) blows toward the south: JSBSim's total wind is -5 m/s north
    (times the power-law shear at the aircraft's height), and the leader flying north at its
    trimmed airspeed makes 5 m/s less ground speed. A 1-cosine gust peaks mid-window."""
    from testbed.runner import make_simulation

    wind = ("environment={wind: {speed_mps: 5, from_deg: 0, shear: {exponent: 0.142857}, "
            "gusts: [{start_s: 4, duration_s: 2, speed_mps: 3, from_deg: 90}]}}")  # fmt: skip
    built = load_and_build("paper_2019_rectangle", [wind], duration_s=5.0)
    sim, rec = make_simulation(built)
    assert sim.run().status == "completed"
    leader = sim.plant.aircraft[-1]
    height = -leader.state().position_m[2]
    factor = (height / 10.0) ** 0.142857
    total = [leader.fdm[f"atmosphere/total-wind-{c}-fps"] * 0.3048 for c in ("north", "east")]
    # at t = 5 s the gust (from the east, blowing west) is at its peak: -3 m/s east
    assert total == pytest.approx([-5.0 * factor, -3.0], abs=0.02)
    st = leader.state()
    assert st.velocity_mps[0] == pytest.approx(st.airspeed_mps - 5.0 * factor, abs=0.6)
    t = rec.t[: rec.count]
    east = rec.extra["wind_e_mps"][: rec.count, 0]
    assert np.all(east[t < 4.0] == 0.0) and east[t == 5.0][0] == pytest.approx(-3.0, abs=1e-9)
