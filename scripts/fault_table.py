"""The README's fault table: each fault kind on the paper scenario, 160 s runs, windows at 60-80 s,
under each middle loop (``paper``, the Sec. VI loop; ``tecs``, docs/tecs.md).

    python scripts/fault_table.py [--loops paper tecs] [--workers 2]

Prints a markdown table: per fault and loop, the status (and which aircraft, when, for a run
that ends badly), the formation's recovery time after the fault (``summary.faults[0]
.recovery_s``, s) and its peak |zeta| (m) from the fault's start until it recovered. The
fault-free twin's recovery from t = 80 s is printed first: the leader turns a corner then, so a
fault whose recovery is the twin's cost the formation nothing measurable.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import yaml

W = {"start_s": 60, "end_s": 80}
CASES: list[tuple[str, list[dict[str, Any]]]] = [
    ("no fault (recovery from 80 s)", []),
    ("GNSS outage of uav1, 20 s", [{"kind": "gps_outage", "agents": ["uav1"], **W}]),
    ("link uav1-uav2 down, 20 s", [{"kind": "link_blackout", "between": ["uav1", "uav2"], **W}]),
    ("every link down, 20 s", [{"kind": "link_blackout", **W}]),
    ("leader's packets lost, 20 s", [{"kind": "leader_link_loss", **W}]),
    ("uav2 silent, 20 s", [{"kind": "agent_silent", "agents": ["uav2"], **W}]),
    ("uav2 lost at 60 s", [{"kind": "agent_lost", "agents": ["uav2"], "start_s": 60}]),
    ("left elevon of uav1 stuck, 3 s",
     [{"kind": "elevon_stuck", "agents": ["uav1"], "start_s": 60, "end_s": 63}]),
    ("left elevon of uav1 stuck, 20 s", [{"kind": "elevon_stuck", "agents": ["uav1"], **W}]),
    ("motor of uav1 off, 5 s",
     [{"kind": "motor_failure", "agents": ["uav1"], "start_s": 60, "end_s": 65}]),
    ("motor of uav1 off for good", [{"kind": "motor_failure", "agents": ["uav1"], "start_s": 60}]),
    ("gust 10 m/s from the west, 4 m/s up, 6 s",
     [{"kind": "gust", "speed_mps": 10, "from_deg": 270, "down_mps": -4, "start_s": 60,
       "end_s": 66}]),
]  # fmt: skip


def run_case(args: tuple[int, str]) -> dict[str, Any]:
    """One run in this process: case ``index`` under middle loop ``loop``; its summary."""
    index, loop = args
    os.environ.setdefault("CI", "1")
    from testbed.build import load_and_build
    from testbed.runner import run_built
    from testbed.scenario import shipped_scenarios

    faults = CASES[index][1]
    data = yaml.safe_load((shipped_scenarios() / "paper_2019_rectangle.yaml").read_text())
    data.update({"name": f"faults_{index}_{loop}", "duration_s": 160, "middle_loop": loop})
    if faults:
        data["faults"] = faults
    with tempfile.TemporaryDirectory(prefix="fault-table-") as tmp:
        path = Path(tmp) / "scenario.yaml"
        path.write_text(yaml.safe_dump(data))
        built = load_and_build(str(path))
    out = run_built(built, keep_series=False)
    summary = out.summary
    if not faults:  # the fault's own measure of recovery, from the end of the windows (80 s)
        from testbed.faults import recovery_time

        rec, m = out.recorder, built.scenario.metrics
        summary["twin_recovery_s"] = recovery_time(
            rec.t[: rec.count], rec.zeta_norm[: rec.count], W["end_s"],
            m.convergence_threshold_m, m.recovery_hold_s,
        )  # fmt: skip
    return summary


def cell(summary: dict[str, Any]) -> str:
    """``status | recovery_s | peak m`` for one run."""
    if summary["status"] != "completed":
        failed = summary.get("failed") or {}
        where = f"{failed.get('aircraft', '?')}, {failed.get('at_s', 0):.1f} s"
        return f"{summary['status']} ({where}) | - | -"
    if "twin_recovery_s" in summary:
        twin = summary["twin_recovery_s"]
        return f"completed | {'-' if twin is None else f'{twin:.1f}'} | -"
    f = summary["faults"][0]
    rec = "-" if f.get("recovery_s") is None else f"{f['recovery_s']:.1f}"
    peak = f.get("peak_error_m")
    return f"completed | {rec} | {'-' if peak is None else f'{peak:.3g}'}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--loops", nargs="+", default=["paper", "tecs"])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    jobs = [(i, loop) for i in range(len(CASES)) for loop in args.loops]
    with ProcessPoolExecutor(args.workers) as pool:
        summaries = dict(zip(jobs, pool.map(run_case, jobs), strict=True))
    head = " | ".join(f"{loop}: status | recovery_s | peak m" for loop in args.loops)
    print(f"| fault | {head} |")
    print("|---|" + "---|---|---|" * len(args.loops))
    for i, (name, _) in enumerate(CASES):
        cells = []
        for loop in args.loops:
            cells.append(cell(summaries[(i, loop)]))
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
