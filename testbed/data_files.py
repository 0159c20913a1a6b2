"""Where the data folders installed with the package (``scenarios/``, ``aircraft/``) are.

An installed package maps them to ``testbed.scenarios`` and ``testbed.aircraft`` (see
pyproject.toml). Running straight from a source checkout without installing (``python -m testbed``
in the repository) finds them at the top of the checkout instead.

Scenarios (the shipped names, sweeps and the regression suite) prefer the working tree: when the
working directory is inside a checkout of this project (a folder with this project's
``pyproject.toml`` and a ``scenarios/`` folder), ``testbed validate unicycle_m3`` reads that
checkout's ``scenarios/unicycle_m3.yaml``, not the copy ``pip install .`` put in site-packages, so
an edit to the clone takes effect without reinstalling. The aircraft models stay the installed
package's (they go with the installed code, like its modules).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

PROJECT_NAME = "formation-testbed"
"""``[project] name`` in pyproject.toml: what marks a folder as a checkout of this project."""


def installed_folder(name: str) -> Path:
    """The folder ``name`` ('scenarios' or 'aircraft') of the installed package or checkout."""
    try:
        return Path(str(resources.files(f"testbed.{name}")))
    except ModuleNotFoundError:
        checkout = Path(__file__).resolve().parents[1] / name
        if checkout.is_dir():
            return checkout
        raise


def checkout_root(start: Path | None = None) -> Path | None:
    """The checkout of this project that holds ``start`` (default: the working directory).

    A checkout is a folder with a ``scenarios/`` folder and a ``pyproject.toml`` naming
    :data:`PROJECT_NAME`; ``start`` and each of its parents are tried. None outside any.
    """
    try:
        here = (start if start is not None else Path.cwd()).resolve()
    except OSError:  # the working directory was deleted
        return None
    for folder in (here, *here.parents):
        project = folder / "pyproject.toml"
        if not (folder / "scenarios").is_dir() or not project.is_file():
            continue
        try:
            text = project.read_text(encoding="utf-8", errors="replace")
        except OSError:
            continue
        if f'name = "{PROJECT_NAME}"' in text:
            return folder
    return None


def data_folder(name: str) -> Path:
    """The folder ``name`` ('scenarios' or 'aircraft') the command line uses.

    ``scenarios`` is the working tree's when the working directory is inside a checkout
    (:func:`checkout_root`), else the installed package's; ``aircraft`` is always the installed
    package's (:func:`installed_folder`).
    """
    if name == "scenarios":
        root = checkout_root()
        if root is not None:
            return root / name
    return installed_folder(name)


def origin_of(path: Path) -> str:
    """Where a shipped file comes from, for messages: 'working tree' or 'installed package'."""
    root = checkout_root()
    try:
        inside = root is not None and path.resolve().is_relative_to(root / "scenarios")
    except OSError:
        inside = False
    return "working tree" if inside else "installed package"
