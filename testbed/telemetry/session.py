"""What a run records besides its run directory's summary and time series: a Rerun recording
(live viewer, server or ``.rrd`` file) and one MAVLink ``.tlog`` per aircraft, with optional live
MAVLink over UDP. Chosen on the command line (``testbed run --spawn/--connect/--rrd/--no-rrd``,
``--no-tlog``, ``--mavlink-udp``); see :class:`TelemetryOptions`.

Recording never changes the simulation: the Rerun block only reads the recorder (it logs the
samples recorded so far in chunks, so a live viewer follows the run), the tlog block only reads
the bus, and neither appears in the summary's block counts.

Nor does a sink that fails stop or lose the run. A file that cannot be written (disk full) is
left as far as it got and named in :attr:`TelemetrySession.errors` (the run directory's writer
verifies every file and reports it: :func:`testbed.run_dir.verify_outputs`). A viewer that is
not there (``--spawn`` without a display or a ``rerun`` binary, ``--connect`` to a dead
address) or goes away is only a window on the run: a warning, every file still written.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from testbed.sim import Bus, Simulation
from testbed.telemetry.info import RunInfo, Samples

TELEMETRY_BLOCKS = ("rerun", "tlog")  # left out of the summary's block counts


@dataclass(frozen=True)
class TelemetryOptions:
    """Where a run's telemetry goes.

    Attributes:
        rrd: ``.rrd`` file to write, or None for none. The CLI's default is
            ``DIR/recording.rrd`` (``staged`` true: written beside the run and moved in with it).
        spawn: start a Rerun viewer and stream to it live.
        connect: stream to a running viewer or server at this URL (``rerun+http://host:port/proxy``).
        tlog: write ``tlog/<id>.tlog`` per follower and ``tlog/leader.tlog`` (JSBSim runs).
        mavlink_udp: ``HOST:PORT`` to stream the same MAVLink live (off by default).
        chunk_s: simulated seconds per Rerun batch (the live viewer lags by about this much).
    """

    rrd: Path | None = None
    spawn: bool = False
    connect: str | None = None
    tlog: bool = True
    mavlink_udp: str | None = None
    chunk_s: float = 1.0

    @property
    def rerun(self) -> bool:
        """True when anything goes to Rerun."""
        return self.rrd is not None or self.spawn or self.connect is not None


class RerunBlock:
    """Logs the recorder's new samples to Rerun every ``chunk`` samples (after the recorder)."""

    name = "rerun"
    sink = True  # only reads: left out of the summary's block counts
    at_end = False  # the last samples are flushed by TelemetrySession.finish
    inputs: tuple[str, ...] = ()
    optional_inputs: tuple[str, ...] = ()  # reads the recorder, not the bus
    outputs: tuple[str, ...] = ()
    handles = ("recorder",)

    def __init__(self, logger: Any, recorder: Samples, period_ticks: int, chunk: int) -> None:
        self.logger = logger
        self.recorder = recorder
        self.period_ticks = period_ticks
        self.chunk = max(int(chunk), 1)
        self.logged = 0
        self.error: str | None = None  # why logging stopped (the run never does)

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        count = self.recorder.count
        if self.error is None and count - self.logged >= self.chunk:
            try:
                self.logger.log_samples(self.recorder, self.logged, count)
            except Exception as exc:  # a sink never stops the run; finish() reports it
                self.error = describe(exc)
            self.logged = count
        return None

    def flush(self) -> None:
        """Log whatever the recorder holds beyond the last chunk."""
        count = self.recorder.count
        if count > self.logged:
            self.logger.log_samples(self.recorder, self.logged, count)
            self.logged = count


def describe(exc: BaseException) -> str:
    """An exception as one line (its message, else its type)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def parse_udp(text: str) -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port); ValueError with what is wrong."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"{text!r} is not HOST:PORT (for example 127.0.0.1:14550)")
    return host, int(port)


class TelemetrySession:
    """The telemetry of one run (``info``: :func:`testbed.assembly.telemetry.run_info`): attach
    its blocks before the run, finish it after.

    Attributes:
        warnings: what the run records less than asked, e.g. a viewer that is not there (each
            also sent to ``warn`` at once, when given).
        errors: file -> why it is incomplete, for the files whose writing failed (filled by
            :meth:`finish`; a file that failed silently is found by verifying it).
    """

    def __init__(
        self,
        options: TelemetryOptions,
        info: RunInfo,
        tlog_dir: Path | None,
        warn: Callable[[str], None] | None = None,
    ) -> None:
        self.options = options
        self.info = info
        self.tlog_dir = tlog_dir
        self._rerun: RerunBlock | None = None
        self._tlog: Any = None
        self._stream: Any = None
        self._logger: Any = None
        self._warn = warn
        self.warnings: list[str] = []
        self.errors: dict[Path, str] = {}

    def _warning(self, message: str) -> None:
        self.warnings.append(message)
        if self._warn is not None:
            self._warn(message)

    def attach(
        self, sim: Simulation, recorder: Samples, run_name: str = "",
        handles: Mapping[str, Any] | None = None,
    ) -> None:  # fmt: skip
        """Append the telemetry blocks to ``sim`` (after every other block: they only read);
        ``recorder`` is the run's recorder (:class:`testbed.recorder.Recorder`), ``handles``
        the run's model handles (:class:`testbed.assembly.Assembly`; the tlogs read the GNSS
        receivers and the FDMs' outputs through them, :func:`testbed.telemetry.tlog.
        tlog_block`)."""
        info = self.info
        control = info.control_period_ticks
        opts = self.options
        if opts.rerun and info.dimension != 3:
            self._warning(
                f"no Rerun recording: the viewer shows 3-D scenes, the scenario has m = "
                f"{info.dimension}"
            )
        elif opts.rerun:
            if not recorder.keep_series:
                raise ValueError("a Rerun recording needs the full time series (keep_series)")
            from testbed.telemetry.rerun_log import (
                APPLICATION_ID,
                RerunLogger,
                open_stream,
                recording_id_for,
            )

            self._stream = open_stream(
                APPLICATION_ID, opts.spawn, opts.connect, opts.rrd,
                recording_id=recording_id_for(info, run_name), warn=self._warning,
            )  # fmt: skip
        if self._stream is not None:  # None: only a viewer was asked for, and it is not there
            self._logger = RerunLogger(self._stream, info)
            self._logger.log_static()
            chunk = round(opts.chunk_s * info.control_hz)
            self._rerun = RerunBlock(self._logger, recorder, control, chunk)
            sim.add(self._rerun)
        if opts.mavlink_udp and not info.aircraft:
            self._warning(
                f"no live MAVLink (--mavlink-udp {opts.mavlink_udp}): only aircraft runs "
                f"(plant: jsbsim) stream MAVLink, this is plant: {info.plant}"
            )
        if info.aircraft and (opts.tlog or opts.mavlink_udp):
            from testbed.telemetry.tlog import UdpMavlinkOutput, tlog_block

            udp = None
            if opts.mavlink_udp:
                host, port = parse_udp(opts.mavlink_udp)
                udp = UdpMavlinkOutput(host, port)
            directory = self.tlog_dir if opts.tlog else None
            self._tlog = tlog_block(info, directory, udp=udp, handles=handles)
            sim.add(self._tlog)

    def finish(self, summary: dict[str, Any] | None) -> None:
        """Flush and close everything (also after a failed run: what was recorded is kept).

        Never raises for a sink: a file that could not be written goes to :attr:`errors`; a
        viewer that did not take the recording (the ``.rrd``, when written, is whole) is a
        warning.
        """
        if self._rerun is not None:
            problem = self._close_rerun(summary)
            self._rerun = None
            rrd = self.options.rrd
            if problem is not None:
                from testbed.telemetry.rerun_log import verify_rrd

                viewer = self.options.spawn or self.options.connect is not None
                if rrd is not None and (not viewer or verify_rrd(rrd) is not None):
                    self.errors[Path(rrd)] = problem
                else:
                    self._warning(f"the Rerun viewer did not get the whole recording: {problem}")
        if self._tlog is not None:
            self._tlog.close()
            for w in self._tlog.writers:
                if w.error is not None and w.path is not None:
                    self.errors[w.path] = w.error
            self._tlog = None

    def _close_rerun(self, summary: dict[str, Any] | None) -> str | None:
        """Log the last samples and the summary, flush and close the stream (always: closing
        writes the ``.rrd`` footer); the first problem met, or None."""
        assert self._rerun is not None
        problem = self._rerun.error
        try:
            self._rerun.flush()
            if summary is not None:
                self._logger.log_summary(summary)
            self._logger.flush()
            self._stream.flush()
        except Exception as exc:  # e.g. the file writer died (disk full), a viewer went away
            problem = problem or describe(exc)
        finally:
            try:
                self._stream.disconnect()
            except Exception as exc:
                problem = problem or describe(exc)
        return problem
