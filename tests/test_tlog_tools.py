"""pymavlink's standard log tools on a real run's tlog, run as a user would (``mavflighttime.py
FILE``, ``mavtogpx.py FILE``, ``mavsummarize.py FILE``) on a 30 s run of the paper scenario.

What the tools read (their source, pymavlink 2.4): mavflighttime and mavsummarize take only
GPS_RAW_INT messages with fix_type >= 3, add the haversine distance (6371 km sphere) between
consecutive ones whose time_usec increases, and count the time in the air from the first one
with groundspeed (``vel``) above 3 m/s; mavtogpx writes a trkpt for each GPS_RAW_INT (and, once a
fix has been seen, each GLOBAL_POSITION_INT) unless told ``--type``. Before this issue's tlogs
had GPS_RAW_INT they reported 0.0 m, wrote 0 points and said "No GPS data".

The distance is checked against the ground track integrated from the run's
``timeseries.parquet`` (the true positions at 10 Hz, q_1, q_2): independent of what the tools
read, the GNSS receiver's measured fixes (1.5 m Gauss-Markov and 0.3 m white error per axis).
"""

from __future__ import annotations

import math
import re
import shutil
import struct
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from testbed.cli import main

DURATION_S = 30
GPS_RAW_INT_ID = 24
GLOBAL_POSITION_INT_ID = 33


def _tool(name: str) -> str:
    """A pymavlink console script: beside the interpreter (a virtual environment) or on PATH."""
    beside = Path(sys.executable).parent / name
    found = str(beside) if beside.exists() else shutil.which(name)
    if found is None:
        pytest.fail(f"{name} (pymavlink's tools) is not installed beside {sys.executable}")
    return found


def _run_tool(name: str, *args: str, cwd: Path) -> str:
    proc = subprocess.run(
        [sys.executable, _tool(name), *args], cwd=cwd, capture_output=True, text=True,
        timeout=120, check=True,
    )  # fmt: skip
    return proc.stdout


def _records(path: Path) -> list[tuple[int, int, bytes]]:
    """(stamp us, message id, payload) of every record, by walking the file ourselves (an
    8-byte big-endian stamp, then a MAVLink 2 frame), not through pymavlink."""
    data = path.read_bytes()
    out, pos = [], 0
    while pos < len(data):
        (stamp,) = struct.unpack_from(">Q", data, pos)
        assert data[pos + 8] == 0xFD
        plen, flags = data[pos + 9], data[pos + 10]
        msg_id = data[pos + 15] | data[pos + 16] << 8 | data[pos + 17] << 16
        out.append((stamp, msg_id, data[pos + 18 : pos + 18 + plen]))
        pos += 8 + 10 + plen + 2 + (13 if flags & 1 else 0)
    assert pos == len(data)
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tools") / "run"
    code = main(["run", "paper_2019_rectangle", "--out", str(out), "--duration",
                 str(DURATION_S), "--quiet", "--no-rrd"])  # fmt: skip
    assert code == 0
    work = out.parent / "work"  # the tools write beside the log: a copy, not the run's
    work.mkdir()
    shutil.copy(out / "tlog" / "uav1.tlog", work / "uav1.tlog")
    return out


def _ground_track_m(run: Path, agent: str, t0: float, t1: float) -> float:
    """Horizontal length (m) of ``agent``'s true track between t0 and t1 (s), from the time
    series."""
    table = pq.read_table(run / "timeseries.parquet").to_pydict()
    rows = [i for i, a in enumerate(table["agent"]) if a == agent]
    t = np.array([table["time_s"][i] for i in rows])
    north = np.array([table["q_1_m"][i] for i in rows])
    east = np.array([table["q_2_m"][i] for i in rows])
    keep = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    return float(np.hypot(np.diff(north[keep]), np.diff(east[keep])).sum())


def _gps_epochs(path: Path) -> list[float]:
    """time_usec (s after the log's epoch, 2019-01-01) of every GPS_RAW_INT."""
    epochs = []
    for _, msg_id, payload in _records(path):
        if msg_id == GPS_RAW_INT_ID:
            payload = payload + bytes(8 - len(payload)) if len(payload) < 8 else payload
            (usec,) = struct.unpack_from("<Q", payload, 0)  # time_usec leads the wire order
            epochs.append(usec * 1e-6 - 1_546_300_800)
    return epochs


def test_mavflighttime_reports_the_flown_distance(run: Path) -> None:
    work = run.parent / "work"
    text = _run_tool("mavflighttime.py", "uav1.tlog", cwd=work)
    dist = float(re.search(r"Total distance travelled: ([0-9.]+) meters", text).group(1))
    minutes, seconds = re.search(r"Total time in air: (\d+):(\d\d)", text).groups()
    epochs = _gps_epochs(work / "uav1.tlog")
    assert len(epochs) == DURATION_S * 5  # a fix every 0.2 s
    truth = _ground_track_m(run, "uav1", epochs[0], epochs[-1])
    assert truth > 0.8 * 18 * (epochs[-1] - epochs[0])  # an X8 at about 18 m/s
    assert dist == pytest.approx(truth, rel=0.05), text
    # in the air from the first fix (18 m/s > its 3 m/s threshold) to the last: 29.8 s
    in_air = 60 * int(minutes) + int(seconds)
    assert math.floor(epochs[-1] - epochs[0]) - 1 <= in_air <= DURATION_S


def test_mavtogpx_writes_one_point_per_gps_message(run: Path) -> None:
    work = run.parent / "work"
    records = _records(work / "uav1.tlog")
    gps = [r for r in records if r[1] == GPS_RAW_INT_ID]
    out = _run_tool("mavtogpx.py", "--type", "GPS_RAW_INT", "--", "uav1.tlog", cwd=work)
    assert f"with {len(gps)} points" in out
    ns = {"g": "http://www.topografix.com/GPX/1/0"}
    points = ET.parse(work / "uav1.tlog.gpx").getroot().findall(".//g:trkpt", ns)
    assert len(points) == len(gps) == DURATION_S * 5
    (lat_e7, lon_e7) = struct.unpack_from("<ii", gps[0][2], 8)  # after time_usec
    assert float(points[0].get("lat")) == pytest.approx(lat_e7 * 1e-7, abs=1e-9)
    assert float(points[0].get("lon")) == pytest.approx(lon_e7 * 1e-7, abs=1e-9)
    # by default it adds every GLOBAL_POSITION_INT after the first fix
    first = next(k for k, r in enumerate(records) if r[1] == GPS_RAW_INT_ID)
    gpi = sum(1 for r in records[first:] if r[1] == GLOBAL_POSITION_INT_ID)
    out = _run_tool("mavtogpx.py", "uav1.tlog", cwd=work)
    assert f"with {len(gps) + gpi} points" in out


def test_mavsummarize_finds_gps_data(run: Path) -> None:
    work = run.parent / "work"
    text = _run_tool("mavsummarize.py", "uav1.tlog", cwd=work)
    assert "No GPS data" not in text
    dist = float(re.search(r"Total distance : ([0-9.]+)m", text).group(1))
    epochs = _gps_epochs(work / "uav1.tlog")
    assert dist == pytest.approx(_ground_track_m(run, "uav1", epochs[0], epochs[-1]), rel=0.05)
