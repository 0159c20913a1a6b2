"""Where the data folders installed with the package (``scenarios/``, ``aircraft/``) are.

An installed package maps them to ``testbed.scenarios`` and ``testbed.aircraft`` (see
pyproject.toml). Running straight from a source checkout without installing (``python -m testbed``
in the repository) finds them at the top of the checkout instead.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def data_folder(name: str) -> Path:
    """The folder ``name`` ('scenarios' or 'aircraft') of the installed package or checkout."""
    try:
        return Path(str(resources.files(f"testbed.{name}")))
    except ModuleNotFoundError:
        checkout = Path(__file__).resolve().parents[1] / name
        if checkout.is_dir():
            return checkout
        raise
