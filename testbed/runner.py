"""One run: wire the blocks for a built scenario, run the loop, and summarise it.

The summary is the ``summary.json`` of the run-directory contract (schema ``testbed.summary/1``);
:mod:`testbed.run_dir` writes the run directory and runs a scenario into one
(:func:`testbed.run_dir.run_to_dir`).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from testbed import __version__
from testbed.assembly import assemble
from testbed.build import Built
from testbed.metrics import (
    a1_violated_at,
    agent_metrics,
    formed_at,
    interagent_rms,
    masked_rms,
    named_windows,
    safety_metrics,
    steady_window,
)
from testbed.recorder import Recorder
from testbed.scenario import Scenario
from testbed.sim import Report, RunResult, Simulation
from testbed.specs import add_spec_results

SUMMARY_SCHEMA = "testbed.summary/1"


@dataclass
class RunOutput:
    """The loop's result, its recorder and the summary dictionary."""

    result: RunResult
    recorder: Recorder
    summary: dict[str, Any]


def make_simulation(built: Built, keep_series: bool = True) -> tuple[Simulation, Recorder]:
    """The wired loop of a built scenario and its recorder (:func:`testbed.assembly.assemble`)."""
    assembly = assemble(built, keep_series)
    return assembly.simulation, assembly.recorder


class _ProgressBar:
    """A tqdm bar in simulated seconds with the real-time factor (wall clock used for display
    only; it never reaches the simulation)."""

    def __init__(self, name: str, duration_s: float, physics_hz: float, start: float) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=duration_s, unit="sim s", desc=name, leave=False,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} sim s "
                        "[{elapsed}<{remaining}{postfix}]")  # fmt: skip
        self.physics_hz = physics_hz
        self.start = start
        self.ticks = 0
        self._shown = start

    def update(self, ticks: int) -> None:
        self.ticks += ticks
        now = time.perf_counter()
        if now - self._shown < 0.25:
            return
        self._shown = now
        sim_s = self.ticks / self.physics_hz
        self.bar.set_postfix_str(f"{sim_s / max(now - self.start, 1e-9):.0f}x real time",
                                 refresh=False)  # fmt: skip
        self.bar.update(sim_s - self.bar.n)

    def close(self) -> None:
        self.bar.close()


class _ProgressLines:
    """Progress for a log (stderr not a terminal: a file, CI, nohup): one line every
    :attr:`interval_s` of wall time, ``NAME: 120/600 sim s, 24x real time, 10 s elapsed``, to
    stderr; none for a run shorter than that. The wall clock is for display only."""

    interval_s = 10.0
    """Wall-clock seconds between lines."""

    def __init__(self, name: str, duration_s: float, physics_hz: float, start: float) -> None:
        self.name = name
        self.duration_s = duration_s
        self.physics_hz = physics_hz
        self.start = start
        self.ticks = 0
        self._shown = start

    def update(self, ticks: int) -> None:
        self.ticks += ticks
        now = time.perf_counter()
        if now - self._shown < self.interval_s:
            return
        self._shown = now
        sim_s = self.ticks / self.physics_hz
        elapsed = now - self.start
        print(f"{self.name}: {sim_s:.0f}/{self.duration_s:.0f} sim s, "
              f"{sim_s / max(elapsed, 1e-9):.0f}x real time, {elapsed:.0f} s elapsed",
              file=sys.stderr, flush=True)  # fmt: skip

    def close(self) -> None:
        """Nothing to clear: the lines stay in the log."""


def run_built(
    built: Built,
    keep_series: bool = True,
    progress: bool = False,
    telemetry: Any = None,
    run_name: str = "",
    pacer: Any = None,
) -> RunOutput:
    """Run a built scenario to its end (or its first failure) and summarise it.

    ``telemetry`` (a :class:`testbed.telemetry.session.TelemetrySession`: Rerun recording,
    tlogs) is attached after every other block and only reads; the summary's block counts leave
    out its blocks (``sink = True``), so recording never changes the outputs. ``pacer`` (a
    :class:`testbed.pacing.Pacer`) paces the loop to the wall clock from its progress callback,
    outside every model: the outputs are those of an unpaced run."""
    assembly = assemble(built, keep_series)
    sim, recorder = assembly.simulation, assembly.recorder
    if telemetry is not None:
        telemetry.attach(sim, recorder, run_name, handles=assembly.handles)
    bar = None
    start = time.perf_counter()
    if progress:  # a bar on a terminal, else periodic lines (a log has no use for a bar)
        kind = _ProgressBar if sys.stderr.isatty() else _ProgressLines
        bar = kind(built.scenario.name, built.scenario.duration_s,
                   built.scenario.rates_hz.physics, start)  # fmt: skip
    summary = None
    callbacks = [c for c in (None if bar is None else bar.update, pacer) if c is not None]
    if pacer is not None:
        pacer.start()
    try:
        try:
            result = sim.run(progress=_each(callbacks))
        finally:
            if bar is not None:
                bar.close()
        wall = time.perf_counter() - start
        for b in sim.blocks:  # sinks (telemetry) only read: they stay out of the counts
            if getattr(b, "sink", False):
                result.fire_counts.pop(b.name, None)
        summary = summarise(built, result, recorder, wall)
        add_reports(summary, sim.reports(recorder), result)
        add_specs(summary, built.scenario)
    finally:
        if telemetry is not None:
            telemetry.finish(summary)
    return RunOutput(result, recorder, summary)


def add_specs(summary: dict[str, Any], scenario: Scenario) -> None:
    """The scenario's ``specs`` (and a run's ``--spec``, :func:`testbed.specs.with_specs`)
    checked against the finished summary: ``summary["specs"]``, one entry per spec (spec,
    field, passed, margin, value, where) and ``summary["specs_passed"]`` (None with no specs);
    :func:`testbed.specs.add_spec_results`."""
    add_spec_results(summary, scenario.specs)


def _each(callbacks: list[Any]) -> Any:
    """One progress callback calling each of ``callbacks`` in turn (None for none)."""
    if len(callbacks) < 2:
        return callbacks[0] if callbacks else None

    def call(ticks: int) -> None:
        for c in callbacks:
            c(ticks)

    return call


SECTIONS = ("network", "failed", "faults")
"""The summary entries blocks fill through their reports, in the order they appear."""


def add_reports(summary: dict[str, Any], reports: list[Report], result: RunResult) -> None:
    """Merge the plant's and the blocks' reports (:meth:`testbed.sim.Simulation.reports`) into
    ``summary``: each report's section in :data:`SECTIONS` order, and its per-agent fields
    into the agent rows in the same order. ``failed`` names the block whose outputs were not
    finite, when one ended the run, else the plant's report (the aircraft whose FDM did)."""
    by_section: dict[str, Report] = {}
    for r in reports:
        if r.section not in SECTIONS:
            raise ValueError(f"a report fills {r.section!r}, which is not a summary section")
        if r.section in by_section:
            raise ValueError(f"two reports fill the summary's {r.section!r}")
        by_section[r.section] = r
    if result.stopped_by not in (None, "plant"):  # a block's outputs were not finite
        by_section["failed"] = Report("failed", {"block": result.stopped_by})
    for name in SECTIONS:
        r = by_section.get(name)
        if r is None:
            continue
        for i, fields in r.agents.items():
            summary["agents"][i].update(fields)
        if r.value is None:
            continue
        if name == "failed":
            summary["failed"] = {**r.value, "status": result.status, "at_s": result.sim_time_s}
        else:
            summary[name] = r.value


def summarise(built: Built, result: RunResult, rec: Recorder, wall_s: float) -> dict[str, Any]:
    """The ``summary.json`` dictionary of the run-directory contract.

    A follower lost by an ``agent_lost`` fault (the recorder's ``lost_at_s``) counts up to the
    sample of its loss and no further: its own figures, the formation's RMS and inter-agent RMS,
    the safety figures (separation, leader distance), and when the formation first formed
    (``formation.formed_at_s``, :func:`formed_at`) all leave its frozen aircraft out after
    that."""
    sc = built.scenario
    k = rec.count
    t = rec.t[:k]
    lows, highs = built.gains.s_low, built.gains.s_high
    n = built.graph.n
    thr = sc.metrics.convergence_threshold_m
    windows = sc.metrics.windows
    zeta_all = rec.zeta_norm[:k]
    counted = t[:, None] <= rec.lost_at_s[None, :] + 1e-9  # (K, n): not yet lost
    formed_s = formed_at(t, zeta_all, counted, thr) if k else None
    agents = []
    for i, agent_id in enumerate(built.graph.ids):
        row: dict[str, Any] = {"id": agent_id}
        ki = max(1, int(np.count_nonzero(counted[:, i]))) if k else 0
        row.update(
            agent_metrics(
                t[:ki],
                rec.zeta_norm[:ki, i],
                rec.s[:ki, i],
                float(lows[i]),
                float(highs[i]),
                thr,
                sc.metrics.steady_after_s,
                formed_s,
                windows,
            )
        )
        row["a1_violated_at_s"] = a1_violated_at(t[:ki], rec.s_d[:ki, i], lows[i], highs[i])
        row["final_speed_error_mps"] = float(abs(rec.s[ki - 1, i] - rec.s_d[ki - 1, i]))
        # [low, high] of S_i (m/s); an infinite bound is written as null
        row["speed_limits_mps"] = [float(lows[i]), float(highs[i])]
        if rec.keep_series:
            row["final_pointing_error"] = float(rec.pointing_error[ki - 1, i])
        row["packets_sent"] = None  # no network model in this plant: links are ideal
        row["packets_received"] = None
        agents.append(row)
    # separation and leader distance from the true positions (a lost agent left out after its
    # loss); the leader is an aircraft only when it flies (jsbsim), else a point
    safety, safety_rows = safety_metrics(
        t, rec.q[:k], rec.q_g[:k], counted, list(built.graph.ids),
        sc.plant == "jsbsim" and sc.leader.kind == "aircraft", sc.metrics.separation_threshold_m,
    )  # fmt: skip
    for row, fields in zip(agents, safety_rows, strict=True):
        row.update(fields)
    steady, too_short = steady_window(t, sc.metrics.steady_after_s)
    masks, _ = named_windows(t, windows)
    whole = masked_rms(zeta_all, counted)  # all counted: the RMS of zeta_all.ravel(), bit for bit

    def in_window(mask: NDArray[np.bool_] | None) -> float | None:
        return None if mask is None else masked_rms(zeta_all, counted & mask[:, None])

    return {
        "schema": SUMMARY_SCHEMA,
        "testbed_version": __version__,
        "scenario": sc.name,
        "seed": sc.seed,
        "status": result.status,
        "plant": sc.plant,
        "dimension": sc.dimension,
        "n_agents": n,
        "sim_time_s": result.sim_time_s,
        "duration_s": sc.duration_s,
        "wall_time_s": wall_s,
        "real_time_factor": result.sim_time_s / wall_s if wall_s > 0 else None,
        "agents": agents,
        "formation": {
            "rms_position_error_m": whole,
            "formed_at_s": formed_s,
            "rms_position_error_formed_m": None if formed_s is None else in_window(t >= formed_s),
            "rms_position_error_steady_m": None if too_short else in_window(steady),
            "rms_position_error_windows_m": {name: in_window(m) for name, m in masks.items()},
            "rms_interagent_error_m": interagent_rms(
                rec.zeta_sq_sum[:k],
                rec.zeta_sum[:k],
                n,
                None if rec.counted is None else rec.counted[:k],
            ),
        },
        "safety": safety,
        "blocks": result.fire_counts,
        "warnings": list(built.warnings) + _run_warnings(sc, t, agents),
    }


def _run_warnings(sc: Scenario, t: NDArray[np.float64], agents: list[dict[str, Any]]) -> list[str]:
    """Warnings only the run can tell (assumption (A1) violated in flight; a steady window, or a
    window of ``metrics.windows``, too short for an RMS), less those the scenario's
    ``warnings.ignore`` silences."""
    out = []
    broken = [(a["id"], a["a1_violated_at_s"]) for a in agents if a["a1_violated_at_s"] is not None]
    if broken and "a1_violated" not in sc.warnings.ignore:
        shown = ", ".join(f"{i} at {at:g} s" for i, at in broken[:6])
        more = f" and {len(broken) - 6} more" if len(broken) > 6 else ""
        out.append(
            f"assumption (A1) violated: the desired speed s_d left the speed limits S_i for "
            f"{shown}{more} (agents[].a1_violated_at_s): Theorem 1 does not hold from then on, "
            "and the speed command of (13) is not bounded by the barrier"
        )
    too_short = steady_window(t, sc.metrics.steady_after_s)[1]
    if too_short and "steady_window" not in sc.warnings.ignore:
        out.append(too_short)
    if "rms_window" not in sc.warnings.ignore:
        out.extend(named_windows(t, sc.metrics.windows)[1])
    return out


WALL_CLOCK_FIELDS = ("wall_time_s", "real_time_factor")
