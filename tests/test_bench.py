"""``testbed bench`` runs end to end and writes the issue's JSON contract (not a timing test: the
figures are only checked to be positive and consistent with each other)."""

from __future__ import annotations

import json

import pytest

from testbed.cli import main


def test_bench_writes_the_json_contract(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--sizes", "1", "--duration", "1", "--repeats", "2",
                 "--json", str(out)]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert "full/raw" in printed and "rec/full" in printed
    (row,) = json.loads(out.read_text())["rows"]
    assert row["n"] == 1 and row["aircraft"] == 2 and row["repeats"] == 2
    keys = ("raw_aircraft_s_per_s", "full_aircraft_s_per_s", "recorded_aircraft_s_per_s")
    assert all(row[k] > 0 for k in keys)
    assert len(row["samples"]) == 2
    ratios = sorted(s["full"] / s["raw"] for s in row["samples"])
    assert row["full_over_raw"] == pytest.approx(sum(ratios) / 2)  # the median of two


@pytest.mark.parametrize("args", [["--sizes", "0"], ["--duration", "0.5"], ["--repeats", "0"]])
def test_bench_rejects_bad_arguments(args, capsys):
    assert main(["bench", *args]) == 2
    assert "error: --" in capsys.readouterr().err
