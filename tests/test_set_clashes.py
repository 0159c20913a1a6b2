"""A ``--set`` on a path that a sweep or a search space also sets would be overwritten without a
word: :func:`testbed.batch.sweep.check_base_overrides` (shared by ``testbed batch`` and ``testbed
falsify``) refuses it, naming the path, who sets it and the field that does. The paths clash
when equal or when one lies inside the other (a whole mapping set above a swept leaf, a leaf
inside a swept mapping), not when one merely starts with the other's letters."""

from __future__ import annotations

from pathlib import Path

import pytest

from testbed.batch.space import check_space, load_space, read_base
from testbed.batch.sweep import check_base_overrides, expand, load_sweep
from testbed.errors import ScenarioError

FIELDS = {"environment.network.loss": "grid.environment.network.loss",
          "formation.gamma": "zip[0].formation.gamma"}  # fmt: skip


def _refused(overrides: list[str]) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        check_base_overrides(overrides, FIELDS, "swept by s.yaml")
    return info.value


@pytest.mark.parametrize(
    ("item", "path", "field"),
    [
        ("environment.network.loss=0.2", "environment.network.loss",
         "grid.environment.network.loss"),  # the same path
        ("environment.network={loss: 0.2}", "environment.network",
         "grid.environment.network.loss"),  # a mapping above the swept leaf
        ("formation.gamma.x=1", "formation.gamma.x", "zip[0].formation.gamma"),  # inside it
        ("  formation.gamma  = 3", "formation.gamma", "zip[0].formation.gamma"),  # as typed
    ],
)  # fmt: skip
def test_a_set_on_or_above_or_inside_a_swept_path_is_refused(item, path, field):
    exc = _refused([item])
    assert (exc.source, exc.field) == ("--set", path)
    assert exc.message == f"is also swept by s.yaml ({field}); drop one of them"


def test_paths_that_only_share_letters_do_not_clash_and_the_first_clash_is_named():
    check_base_overrides(["environment.network.loss_burst=2", "formation.gammas=1", "seed=3"],
                         FIELDS, "swept by s.yaml")  # fmt: skip
    exc = _refused(["seed=1", "formation={gamma: 2}", "environment.network.loss=0"])
    assert exc.field == "formation"  # the first --set that clashes, against the swept field
    assert "(zip[0].formation.gamma)" in exc.message


def test_batch_names_the_sweep_file_and_its_field(tmp_path: Path):
    path = tmp_path / "sweep.yaml"
    path.write_text("grid:\n  formation.gamma: [1, 2]\n")
    with pytest.raises(ScenarioError) as info:
        expand(["unicycle_m3"], load_sweep(path), None, ["formation={gamma: 2}"])
    assert (info.value.source, info.value.field) == ("--set", "formation")
    assert info.value.message == (f"is also swept by {path} (grid.formation.gamma); drop one "
                                  "of them")  # fmt: skip


def test_falsify_names_the_space_file_and_its_axis(tmp_path: Path):
    path = tmp_path / "space.yaml"
    path.write_text("space:\n  formation.gamma: {uniform: [1, 2]}\n")
    space = load_space(path)
    overrides = ["formation.gamma=1.5"]
    base = read_base("unicycle_m3", overrides)
    with pytest.raises(ScenarioError) as info:
        check_space(space, base, overrides)
    assert (info.value.source, info.value.field) == ("--set", "formation.gamma")
    assert info.value.message == (f"is also an axis of {path} (space.formation.gamma); drop "
                                  "one of them")  # fmt: skip
