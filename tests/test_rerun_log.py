"""Rerun logging of a formation run (testbed.telemetry.rerun_log), read back with Rerun's reader.

The default scenario (three X8s: leader + uav1, uav2) runs for 20 s; the recorder is logged in
1-second pieces to .rrd files (coalesced into 10 s batches, and unbatched), the streams are
closed, and the files are read back with ``rerun.chunk.RrdReader`` (and checked by the
``rerun rrd verify`` CLI). No viewer is ever spawned.

Analytics: the Rerun SDK, CLI and viewer skip analytics when the ``CI`` environment variable is
set (persistently: ``rerun analytics disable``); it is set here for the module's duration, and
``RERUN=on`` so a user's ``RERUN=off`` cannot disable the streams.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rerun")

DURATION_S = 20.0
PIECE = 10  # samples per log_samples call (1 s at 10 Hz)


def _snapshot(rec) -> dict[str, Any]:
    """Copies of every array the recorder holds."""
    out: dict[str, Any] = {}
    for name, value in vars(rec).items():
        if isinstance(value, np.ndarray):
            out[name] = value.copy()
        elif isinstance(value, dict):
            out[name] = {k: np.array(v, copy=True) for k, v in value.items()}
        else:
            out[name] = value
    return out


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and np.array_equal(a, b, equal_nan=True)
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return a == b


def _read(path: Path) -> tuple[dict[str, dict[str, list]], dict[str, dict[str, Any]]]:
    """(temporal, static) of the recording in an .rrd: entity -> component -> values.

    Every value is one row: the list of the component's instances. Temporal values are lists of
    (sim_time ns, value), sorted by time.
    """
    import pyarrow as pa
    import rerun.chunk as rc

    temporal: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    static: dict[str, dict[str, Any]] = defaultdict(dict)
    for chunk in rc.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = [c for c in batch.schema.names if ":" in c]
        if chunk.is_static:
            for c in names:
                static[chunk.entity_path][c] = batch.column(c).to_pylist()[0]
            continue
        assert "sim_time" in batch.schema.names, chunk.entity_path
        times = batch.column("sim_time").cast(pa.int64()).to_pylist()
        for c in names:
            temporal[chunk.entity_path][c].extend(
                zip(times, batch.column(c).to_pylist(), strict=True)
            )
    for comps in temporal.values():
        for values in comps.values():
            values.sort(key=lambda tv: tv[0])
    return temporal, static


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    """Run the default scenario, log it twice (batched and unbatched), read both files back."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CI", "1")  # Rerun: no analytics
        mp.setenv("RERUN", "on")
        from testbed.assembly.telemetry import run_info
        from testbed.build import load_and_build
        from testbed.runner import make_simulation
        from testbed.telemetry import rerun_log

        built = load_and_build("paper_2019_rectangle", [], duration_s=DURATION_S)
        sim, rec = make_simulation(built)
        sim.run()
        before = _snapshot(rec)
        out = tmp_path_factory.mktemp("rerun")
        files = {}
        for label, batch_s in (("batched", 10.0), ("unbatched", 0.0)):
            path = out / f"{label}.rrd"
            stream = rerun_log.open_stream(
                rerun_log.APPLICATION_ID,
                spawn=False,
                connect=None,
                rrd_path=path,
                recording_id=rerun_log.recording_id_for(run_info(built), label),
            )
            log = rerun_log.RerunLogger(stream, run_info(built), strict=True, batch_s=batch_s)
            log.log_static()
            for k in range(0, rec.count, PIECE):
                log.log_samples(rec, k, k + PIECE)
            log.log_summary({"duration_s": DURATION_S, "agents": [{"id": "uav1", "rms_m": 1.5}]})
            log.close()
            files[label] = path
        after = _snapshot(rec)
        read = {label: _read(path) for label, path in files.items()}
        verify = None
        cli = Path(sys.executable).with_name("rerun")
        if cli.exists():
            env = dict(os.environ, CI="1")
            verify = subprocess.run(
                [str(cli), "rrd", "verify", *map(str, files.values())],
                capture_output=True,
                text=True,
                env=env,
                timeout=120,
            )
    return built, rec, before, after, files, read, verify


def _expected_tree(built) -> set[str]:
    ids = list(built.graph.ids)
    paths = {
        "/world",
        "/world/leader/aircraft",
        "/world/leader/trail",
        "/world/leader/frame",
        "/world/links/graph",
        "/world/links/leader",
        "/docs/scenario",
        "/docs/summary",
    }
    for a in ids:
        paths |= {f"/world/agents/{a}/{leaf}" for leaf in ("aircraft", "trail", "desired")}
    paths |= {
        f"/plots/{q}"
        for q in (
            "error_norm",
            "error_body",
            "speed",
            "airspeed",
            "roll",
            "pitch",
            "throttle",
            "packet_age",
            "wind",
            "estimate_error",
        )
    }
    return paths


def test_logging_does_not_touch_the_recorder(logged):
    _, rec, before, after, *_ = logged
    assert rec.count == int(DURATION_S * 10) + 1
    assert before.keys() == after.keys()
    for name in before:
        assert _same(before[name], after[name]), name


@pytest.mark.parametrize("label", ["batched", "unbatched"])
def test_entity_tree_and_one_row_per_control_step(logged, label):
    built, rec, *_, read, _ = logged
    temporal, static = read[label]
    present = set(temporal) | set(static)
    missing = _expected_tree(built) - present
    assert not missing, sorted(missing)
    # no speed limits in this scenario: no limit series
    assert not any(p.endswith("/limits") for p in present)
    t_ns = np.rint(rec.t[: rec.count] * 1e9).astype(np.int64)
    for path, comps in temporal.items():
        for comp, values in comps.items():
            times = np.array([tv[0] for tv in values])
            assert np.array_equal(times, t_ns), (path, comp, len(times), rec.count)
    # static content
    assert static["/world"]["ViewCoordinates:xyz"] is not None
    assert "LineStrips3D:strips" in static["/world/agents/uav1/aircraft"]
    assert "paper_2019_rectangle" in static["/docs/scenario"]["TextDocument:text"][0]
    assert static["/docs/summary"]["TextDocument:media_type"] == ["text/markdown"]
    assert "rms_m" in static["/docs/summary"]["TextDocument:text"][0]
    names = static["/plots/error_body"]["SeriesLines:names"]
    assert names == [f"{a} {c}" for a in built.graph.ids for c in ("fwd", "right", "down")]
    assert len(static["/plots/error_body"]["SeriesLines:colors"]) == len(names)


@pytest.mark.parametrize("label", ["batched", "unbatched"])
def test_values_match_the_recorder(logged, label):
    built, rec, *_, read, _ = logged
    temporal, _ = read[label]
    n = rec.count

    def series(path: str, comp: str) -> list:
        return [v for _, v in temporal[path][comp]]

    # one entity per quantity: the agents' series side by side, in agent order
    norm = np.array(series("/plots/error_norm", "Scalars:scalars"))
    np.testing.assert_array_equal(norm, rec.zeta_norm[:n])  # float64, exact
    body = np.array(series("/plots/error_body", "Scalars:scalars"))
    np.testing.assert_array_equal(body[:, 3:6], rec.zeta_g[:n, 1])
    speed = np.array(series("/plots/speed", "Scalars:scalars"))
    np.testing.assert_array_equal(speed[:, :2], np.column_stack([rec.s_d[:n, 0], rec.s[:n, 0]]))
    roll = np.array(series("/plots/roll", "Scalars:scalars"))
    np.testing.assert_allclose(
        roll[:, 2:4],
        np.degrees(
            np.column_stack([rec.extra["roll_cmd_rad"][:n, 1], rec.extra["roll_rad"][:n, 1]])
        ),
    )
    # poses are float32 in Rerun
    leader = np.array(series("/world/leader/aircraft", "Transform3D:translation"))[:, 0]
    np.testing.assert_allclose(leader, rec.q_g[:n], rtol=1e-6, atol=1e-3)
    agent = np.array(series("/world/agents/uav1/aircraft", "Transform3D:translation"))[:, 0]
    np.testing.assert_allclose(agent, rec.q[:n, 0], rtol=1e-6, atol=1e-3)
    desired = np.array(series("/world/agents/uav2/desired", "Points3D:positions"))[:, 0]
    np.testing.assert_allclose(desired, rec.q_des[:n, 1], rtol=1e-6, atol=1e-3)
    # the leader frame: 3 arrows per row from q_g along the columns of R_g, 10 m
    arrows = series("/world/leader/frame", "Arrows3D:vectors")
    k = n // 2
    np.testing.assert_allclose(np.array(arrows[k]), 10.0 * rec.R_g[k].T, atol=1e-4)
    # trails join: segment k runs from q(k-1) to q(k)
    trail = series("/world/agents/uav2/trail", "LineStrips3D:strips")
    np.testing.assert_allclose(np.array(trail[k][0]), rec.q[[k - 1, k], 1], rtol=1e-6, atol=1e-3)
    # one half-link per directed edge
    links = series("/world/links/graph", "LineStrips3D:strips")
    assert all(len(row) == len(built.graph.receiver) for row in links)


def test_rrd_verify_cli(logged):
    verify = logged[-1]
    if verify is None:
        pytest.skip("no rerun CLI beside the interpreter")
    assert verify.returncode == 0, verify.stdout + verify.stderr


def test_helpers():
    from scipy.spatial.transform import Rotation

    from testbed.telemetry import rerun_log

    rng = np.random.default_rng(3)
    rpy = rng.uniform(-3.0, 3.0, size=(20, 3)) * np.array([1.0, 0.5, 1.0])
    q = rerun_log.euler_to_quat_xyzw(rpy[:, 0], rpy[:, 1], rpy[:, 2])
    ref = Rotation.from_euler("ZYX", rpy[:, ::-1]).as_quat()
    np.testing.assert_allclose(np.abs(np.einsum("ka,ka->k", q, ref)), 1.0, atol=1e-12)
    colors = rerun_log.age_colors(np.array([0.0, 0.1, 5.0, np.inf, np.nan]), 0.2, 1.0)
    assert colors[0].tolist() == colors[1].tolist() == rerun_log.FRESH_COLOR.astype(int).tolist()
    assert colors[2].tolist() == colors[3].tolist() == rerun_log.STALE_COLOR.astype(int).tolist()
    assert colors[4].tolist() == list(rerun_log.NO_AGE_COLOR)
    with pytest.raises(ValueError, match="sink"):
        rerun_log.open_stream("x", spawn=False, connect=None, rrd_path=None)
    t = rerun_log.sim_time_ns(np.array([0.3, 59.9]))
    assert t.astype(np.int64).tolist() == [300_000_000, 59_900_000_000]
    md = rerun_log.summary_markdown({"a": 1.25, "net": {"loss": 0.03}, "agents": [{"id": "u"}]})
    assert "| a | 1.25 |" in md and "## net" in md and "| u |" in md
