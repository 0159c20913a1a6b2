"""Real-time pacing (``testbed run --speed K`` / ``--realtime``): the pacer's schedule on an
injected clock (no wall time is measured or bounded here), a paced run writes the same bytes as
an unpaced one, and the flags' bad input; ``--mavlink-udp`` on a plant that streams nothing is
refused rather than silently sending nothing."""

from __future__ import annotations

from pathlib import Path

import pytest

import testbed.pacing
from testbed.cli import main
from testbed.pacing import Pacer


class FakeClock:
    """A monotonic clock that only moves when told to (``advance``) or slept on."""

    def __init__(self, start: float = 100.0) -> None:
        self.now = start
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        assert seconds > 0
        self.sleeps.append(seconds)
        self.now += seconds


def test_the_schedule_is_sim_time_over_speed() -> None:
    """However the ticks come in, after each call the clock stands at start + t_sim / K."""
    clock = FakeClock()
    pacer = Pacer(4.0, 120.0, clock=clock, sleep=clock.sleep)
    pacer.start()
    chunks = [12, 12, 1, 11, 24, 120, 7, 5]
    done = 0
    for i, ticks in enumerate(chunks):
        clock.now += 0.001 * i  # the loop's own work takes a little wall time
        pacer(ticks)
        done += ticks
        assert clock.now == pytest.approx(100.0 + done / 120.0 / 4.0, abs=1e-12)
    assert pacer.ticks == done and pacer.behind == 0 and pacer.report() is None
    assert sum(clock.sleeps) == pytest.approx(pacer.slept_s)
    worked = sum(0.001 * i for i in range(len(chunks)))
    assert sum(clock.sleeps) == pytest.approx(done / 120.0 / 4.0 - worked)


def test_a_loop_that_falls_behind_is_told_once_and_counted() -> None:
    clock = FakeClock(0.0)
    said: list[str] = []
    pacer = Pacer(10.0, 100.0, clock=clock, sleep=clock.sleep, warn=said.append)
    pacer.start()
    for _ in range(5):  # 1 s of simulated time due in 0.1 s; each step takes 0.5 s
        clock.now += 0.5
        pacer(100)
    assert clock.sleeps == []  # never sleeps while behind
    assert pacer.behind == 5 and len(said) == 1 and "--speed 10" in said[0]
    assert pacer.max_lag_s == pytest.approx(5 * 0.5 - 0.5)  # 2.5 s elapsed, 0.5 s due
    assert "5 step(s)" in pacer.report()
    clock.now += 0.0  # back on time once the simulation is ahead again: it sleeps
    pacer(10_000)
    assert clock.sleeps and clock.now == pytest.approx(10_500 / 100 / 10)


def test_a_small_lag_within_the_tolerance_is_not_behind() -> None:
    clock = FakeClock(0.0)
    pacer = Pacer(1.0, 100.0, clock=clock, sleep=clock.sleep, tolerance_s=0.1)
    pacer.start()
    clock.now = 1.05
    pacer(100)  # due at 1.0 s, 0.05 s late
    assert pacer.behind == 0 and clock.sleeps == []


@pytest.mark.parametrize("speed", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_speeds_are_refused(speed: float) -> None:
    with pytest.raises(ValueError, match="speed"):
        Pacer(speed, 120.0)


def _files(run: Path) -> dict[str, bytes]:
    names = ["timeseries.parquet", *sorted(f"tlog/{p.name}" for p in (run / "tlog").glob("*"))]
    return {name: (run / name).read_bytes() for name in names}


def test_a_paced_run_writes_the_same_bytes(tmp_path: Path, monkeypatch) -> None:
    """``--speed 3`` through the command line, its pacer on a clock that never moves (so it
    sleeps after every plant advance): the time series and tlogs equal an unpaced run's."""
    args = ["--duration", "3", "--quiet", "--no-rrd"]
    clock = FakeClock(0.0)
    made: list[Pacer] = []

    def frozen(*a, **kw) -> Pacer:  # the clock stands still: every step is ahead of time
        p = Pacer(*a, **kw, clock=lambda: 0.0, sleep=clock.sleeps.append)
        made.append(p)
        return p

    monkeypatch.setattr(testbed.pacing, "Pacer", frozen)
    assert main(["run", "paper_2019_rectangle", "--out", str(tmp_path / "paced"), "--speed", "3",
                 *args]) == 0  # fmt: skip
    assert main(["run", "paper_2019_rectangle", "--out", str(tmp_path / "free"), *args]) == 0
    (pacer,) = made
    assert pacer.speed == 3.0 and pacer.ticks == 3 * 120
    assert len(clock.sleeps) > 30  # at least once per control period (10 Hz for 3 s)
    assert clock.sleeps == sorted(clock.sleeps)
    assert clock.sleeps[-1] == pytest.approx(3.0 / 3.0)  # the last tick is due at 3 s / K
    paced, free = _files(tmp_path / "paced"), _files(tmp_path / "free")
    assert len(paced) == 4 and paced.keys() == free.keys()
    for name in paced:
        assert paced[name] == free[name], name


def test_realtime_is_speed_one(tmp_path: Path, monkeypatch) -> None:
    made: list[Pacer] = []

    def frozen(*a, **kw) -> Pacer:
        p = Pacer(*a, **kw, clock=lambda: 0.0, sleep=lambda s: None)
        made.append(p)
        return p

    monkeypatch.setattr(testbed.pacing, "Pacer", frozen)
    out = tmp_path / "r"
    assert main(["run", "unicycle_m2", "--out", str(out), "--duration", "1", "--quiet",
                 "--no-rrd", "--realtime"]) == 0  # fmt: skip
    assert [p.speed for p in made] == [1.0]


@pytest.mark.parametrize("speed", ["0", "nan", "-2", "inf"])
def test_bad_speed_flags_exit_2(tmp_path: Path, capsys, speed: str) -> None:
    code = main(["run", "unicycle_m2", "--out", str(tmp_path / "x"), "--quiet", "--speed", speed])
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error")]
    assert code == 2
    assert len(err) == 1 and err[0].startswith("error: --speed: must be a number > 0")
    assert not (tmp_path / "x").exists()


def test_speed_and_realtime_together_exit_2(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["run", "unicycle_m2", "--out", str(tmp_path / "x"), "--speed", "2", "--realtime"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "error: argument --realtime: not allowed with argument --speed" in err
    assert "Traceback" not in err


def test_mavlink_udp_on_a_unicycle_run_is_refused(tmp_path: Path, capsys) -> None:
    """The unicycle plant has no vehicles to stream: a clear error, not a silent nothing."""
    code = main(["run", "unicycle_m3", "--out", str(tmp_path / "u"), "--quiet",
                 "--mavlink-udp", "127.0.0.1:14550"])  # fmt: skip
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error")]
    assert code == 2
    assert err == ["error: --mavlink-udp: plant unicycle streams no MAVLink (only aircraft "
                   "runs, plant: jsbsim, have vehicles to stream)"]  # fmt: skip
    assert not (tmp_path / "u").exists()
