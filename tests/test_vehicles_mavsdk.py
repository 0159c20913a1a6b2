"""A third-party MAVLink client drives ``testbed vehicles`` as it would ArduPlane (issue 19):
MAVSDK (the ``mavsdk`` package, MAVSDK's native C++ library behind a Python binding; chosen over
MAVProxy for CI: measured 25 s and 49 MB into a fresh venv against MAVProxy's 209 s and
1.3 GB, which pulls in VTK and OpenCV).

MAVSDK discovers the vehicle (autopilot ArduPilot, fixed wing), reads its position and attitude,
lists its parameters, sets ROLL_LIMIT_DEG and reads it back, sees FBWA (HEARTBEAT custom_mode 5)
and a mode change to STABILIZE it commands itself (MAV_CMD_DO_SET_MODE); and the set takes
effect: full right stick then banks to the new limit, not the default 50 deg.
"""

from __future__ import annotations

import asyncio
import json
import math

import pytest
from test_vehicles import HIGH_CIRCLE
from vehicles_harness import Server

mavsdk = pytest.importorskip("mavsdk", minversion="4")
from mavsdk.asyncio import Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.mavlink_direct import MavlinkMessage  # noqa: E402


async def _first(gen, where=lambda _x: True, timeout: float = 30.0):
    async def take():
        async for x in gen:
            if where(x):
                return x

    return await asyncio.wait_for(take(), timeout)


async def _fly(port: int, sysid: int) -> dict:
    seen: dict = {}
    # MAVSDK as system 255 (SYSID_MYGCS): its ground-station default id is not one the vehicle
    # takes overrides from, as with ArduPilot
    config = Configuration.create_manual(255, 190, True)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(f"udpout://127.0.0.1:{port}")
        system = await sdk.first_autopilot(timeout_s=30.0)
        assert system is not None
        seen["ids"] = (await system.get_system_id(), int(await system.autopilot_type()),
                       int(await system.vehicle_type()))  # fmt: skip
        tel, par, direct = TelemetryAsync(system), ParamAsync(system), MavlinkDirectAsync(system)
        seen["position"] = await _first(tel.subscribe_position())
        seen["attitude"] = await _first(tel.subscribe_attitude_euler())
        params = await par.get_all_params()
        seen["names"] = {p.name for p in params.float_params}
        seen["roll_limit_before"] = await par.get_param_float("ROLL_LIMIT_DEG")
        await par.set_param_float("ROLL_LIMIT_DEG", 25.0)
        seen["roll_limit_after"] = await par.get_param_float("ROLL_LIMIT_DEG")

        def mode(msg) -> int:
            return json.loads(msg.fields_json)["custom_mode"]

        seen["mode_before"] = mode(await _first(direct.subscribe_message("HEARTBEAT")))

        async def bank(seconds: float) -> list[float]:
            """Full right stick for ``seconds`` of simulated time: the roll angles (deg)."""
            rolls, start = [], None
            async for a in tel.subscribe_attitude_euler():
                t = a.timestamp_us / 1e6
                start = t if start is None else start
                rolls.append(a.roll_deg)
                fields = {"target_system": sysid, "target_component": 1, "chan1_raw": 2000,
                          "chan2_raw": 1500, "chan3_raw": 1500,
                          **{f"chan{c}_raw": 65535 for c in range(4, 9)}}  # fmt: skip
                await direct.send_message(MavlinkMessage(
                    "RC_CHANNELS_OVERRIDE", 255, 190, sysid, 1, json.dumps(fields)))  # fmt: skip
                if t - start >= seconds:
                    return rolls
            return rolls

        seen["rolls"] = await asyncio.wait_for(bank(6.0), 60)
        command = {"target_system": sysid, "target_component": 1, "command": 176,
                   "confirmation": 0, "param1": 1, "param2": 2, "param3": 0, "param4": 0,
                   "param5": 0, "param6": 0, "param7": 0}  # fmt: skip
        ack = await direct.send_command(MavlinkMessage("COMMAND_LONG", 255, 190, sysid, 1,
                                                       json.dumps(command)))  # fmt: skip
        seen["ack"] = json.loads(ack.fields_json)["result"]
        seen["mode_after"] = mode(await _first(direct.subscribe_message("HEARTBEAT"),
                                               where=lambda m: mode(m) != 5))  # fmt: skip
    return seen


def test_mavsdk_reads_sets_and_sees_the_mode(tmp_path):
    (tmp_path / "high_circle.yaml").write_text(HIGH_CIRCLE)
    server = Server(tmp_path / "run", str(tmp_path / "high_circle.yaml"), 8.0)
    try:
        _, port, sysid = server.endpoints["uav1"]
        seen = asyncio.run(asyncio.wait_for(_fly(port, sysid), 150))
    finally:
        code, _, err = server.stop()
    assert code == 0, err
    assert seen["ids"] == (1, 2, 2)  # system 1, MAVSDK's Autopilot.ARDUPILOT, fixed wing
    pos, att = seen["position"], seen["attitude"]
    # uav1 starts 490 m above the origin (38.05 N, 84.60 W) and 60 m south, 330 m west of it
    assert pos.relative_altitude_m == pytest.approx(490.0, abs=15.0)
    assert pos.latitude_deg == pytest.approx(38.05 - 60 / 111_000, abs=0.003)
    assert pos.longitude_deg == pytest.approx(-84.60 - 330 / (111_000 * math.cos(0.664)), abs=0.004)
    assert abs(att.roll_deg) < 45 and abs(att.pitch_deg) < 30
    served = {"ROLL_LIMIT_DEG", "PTCH_LIM_MAX_DEG", "RC_OVERRIDE_TIME", "SYSID_MYGCS"}
    assert served <= seen["names"]
    assert (seen["roll_limit_before"], seen["roll_limit_after"]) == (50.0, 25.0)
    settled = seen["rolls"][-15:]
    assert 20.0 < sum(settled) / len(settled) < 29.0  # the new 25 deg limit, not 50
    assert seen["mode_before"] == 5 and seen["ack"] == 0 and seen["mode_after"] == 2
