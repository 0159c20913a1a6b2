"""The stale-leader policies (environment.network.leader_stale): what followers assume of a
leader whose packets stopped.

Checked against an analytic circle (the constant-turn model must reproduce it), against the
straight line, against its own derivatives (a sign error in a turn term fails), and in flight:
the leader's packets lost for 20 s as it enters a corner.
"""

from __future__ import annotations

import numpy as np
import pytest

from testbed.environment.sensing import stale_leader_signals
from testbed.leaders import Circle

SPEED, RADIUS = 18.0, 60.0


def _circle(t: float, clockwise: bool = True):
    """(q_g, q_g_dot, q_g_ddot, R_g, R_g_dot, R_g_ddot) of a level circle at t, batched (1, ...)."""
    sample = Circle(3, SPEED, RADIUS, (0.0, 0.0), 100.0, clockwise).sample(t).at(0)
    return tuple(np.asarray(x, dtype=float)[None] for x in sample)


@pytest.mark.parametrize("clockwise", [True, False])
def test_the_turn_model_flies_the_circle_it_saw(clockwise):
    q0, v0, _, R0, R0_dot, _ = _circle(3.0, clockwise)
    for age in (0.5, 4.0, 15.0):  # up to more than a quarter circle
        got = stale_leader_signals("turn", q0, v0, R0, R0_dot, np.array([age]), 2.0)
        want = _circle(3.0 + age, clockwise)
        for g, w, name in zip(got, want, ("q", "v", "a", "R", "R_dot", "R_ddot"), strict=True):
            assert np.allclose(g, w, atol=1e-6), (name, age, g, w)


def test_straight_is_the_line_at_the_last_velocity_with_no_turn_terms():
    q0, v0, _, R0, R0_dot, _ = _circle(3.0)
    age = np.array([7.0])
    q, v, a, R, R_dot, R_ddot = stale_leader_signals("straight", q0, v0, R0, R0_dot, age, 2.0)
    assert np.allclose(q, q0 + v0 * 7.0, atol=1e-9) and np.allclose(v, v0)
    assert np.allclose(R, R0) and not a.any() and not R_dot.any() and not R_ddot.any()


def test_decay_turns_at_most_omega_tau_and_starts_like_the_turn_model():
    q0, v0, _, R0, R0_dot, _ = _circle(3.0)
    omega0, tau = SPEED / RADIUS, 2.0
    heading0 = np.arctan2(v0[0, 1], v0[0, 0])
    for age in (1.0, 5.0, 60.0):
        _, v, *_ = stale_leader_signals("decay", q0, v0, R0, R0_dot, np.array([age]), tau)
        turned = np.angle(np.exp(1j * (np.arctan2(v[0, 1], v[0, 0]) - heading0)))
        assert turned == pytest.approx(omega0 * tau * (1 - np.exp(-age / tau)), abs=1e-9)
    short = np.array([1e-6])
    a = stale_leader_signals("decay", q0, v0, R0, R0_dot, short, tau)
    b = stale_leader_signals("turn", q0, v0, R0, R0_dot, short, tau)
    # the same motion at first; only R_g_ddot differs, by the fading rate omega_dot = -omega/tau
    assert all(np.allclose(x, y, atol=1e-5) for x, y in zip(a[:5], b[:5], strict=True))
    S = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    assert np.allclose(a[5] - b[5], -omega0 / tau * (S @ a[3][0]), atol=1e-5)


@pytest.mark.parametrize("policy", ["straight", "turn", "decay"])
def test_each_policy_is_consistent_with_its_own_motion(policy):
    """q_g_dot, q_g_ddot, R_g_dot and R_g_ddot are the derivatives of the predicted q_g, R_g."""
    q0, v0, _, R0, R0_dot, _ = _circle(3.0)
    eps, age = 1e-3, 5.0

    def at(x):
        return stale_leader_signals(policy, q0, v0, R0, R0_dot, np.array([x]), 2.0)

    lo, mid, hi = at(age - eps), at(age), at(age + eps)
    assert np.allclose((hi[0] - lo[0]) / (2 * eps), mid[1], atol=1e-5)  # q_g_dot
    assert np.allclose((hi[1] - lo[1]) / (2 * eps), mid[2], atol=1e-5)  # q_g_ddot
    assert np.allclose((hi[3] - lo[3]) / (2 * eps), mid[4], atol=1e-6)  # R_g_dot
    assert np.allclose((hi[4] - lo[4]) / (2 * eps), mid[5], atol=1e-5)  # R_g_ddot


def test_hold_is_not_a_motion_model():
    q0, v0, _, R0, R0_dot, _ = _circle(3.0)
    with pytest.raises(ValueError, match="hold"):
        stale_leader_signals("hold", q0, v0, R0, R0_dot, np.array([1.0]), 2.0)


def test_cut_off_mid_corner_the_default_policy_keeps_the_formation_near_its_slots(tmp_path):
    """The leader's packets are lost for 20 s from 62 s, as it is half-way through the
    rectangle's first corner. ``hold`` (the followers' old behaviour: straight position, the
    last turn terms held) drifts about 300 m from the slots; ``decay`` (the default) predicts
    the rest of the turn and stays within a third of that. Catches a policy that does nothing
    (peaks equal) or turns the wrong way (peak above hold's)."""
    import json

    import yaml

    from testbed.cli import main
    from testbed.scenario import shipped_scenarios

    data = yaml.safe_load((shipped_scenarios() / "paper_2019_rectangle.yaml").read_text())
    fault = {"kind": "leader_link_loss", "start_s": 62.0, "end_s": 82.0}
    data.update({"name": "corner", "duration_s": 100.0, "faults": [fault]})
    path = tmp_path / "corner.yaml"
    path.write_text(yaml.safe_dump(data))
    peaks = {}
    for policy in ("hold", "decay"):
        out = tmp_path / policy
        args = ["run", str(path), "--out", str(out), "--no-rrd", "--no-tlog", "--quiet",
                "--set", f"environment.network.leader_stale={policy}"]  # fmt: skip
        assert main(args) == 0
        summary = json.loads((out / "summary.json").read_text())
        peaks[policy] = summary["faults"][0]["peak_error_m"]
    assert peaks["hold"] > 200.0, peaks  # the fault bites
    assert peaks["decay"] < peaks["hold"] / 3.0, peaks
