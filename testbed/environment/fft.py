"""The two 2-D FFTs of the turbulence synthesis (:mod:`.turbulence`): SciPy's own pocketfft,
called without importing :mod:`scipy.fft`.

Why: ``import scipy.fft`` costs about 0.25 s on this project's 2-core reference machine (it pulls
in ``scipy.special`` and the array-API layer, and rewrites docstrings), a sixth of a short
``testbed run``. The transforms themselves are SciPy's compiled pocketfft extension
(``scipy/fft/_pocketfft/pypocketfft``), which imports nothing of SciPy: this module loads that
extension from SciPy's installed folder (about 1 ms) and calls it with exactly the arguments
``scipy.fft.rfft2`` and ``scipy.fft.fft2`` pass it (``norm=None``: inorm 0; one worker, SciPy's
default), so the results are SciPy's bit for bit (``tests/test_fft.py`` compares them).

The extension is a private part of SciPy. If it is missing, cannot be loaded, answers with
another signature or fails a small check against :mod:`numpy.fft` (its meaning changed), this
module uses :mod:`scipy.fft` itself, which gives the same bits at its import's cost.
:func:`backend` says which one is in use. Once SciPy's own ``scipy.fft`` is imported in the
process, its extension is used.

Conventions are SciPy's: forward transforms with no normalisation,
X[k, l] = sum_mn x[m, n] exp(-2 pi i (k m / M + l n / N)).
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

EXTENSION = "scipy.fft._pocketfft.pypocketfft"
"""The extension's module name (its init function is named after the last part)."""

_AXES = (0, 1)
_INORM = 0  # scipy.fft's norm=None ("backward") on a forward transform
_WORKERS = 1  # scipy.fft's default

_loaded: ModuleType | None = None
_scipy_fft: ModuleType | None = None


def _extension_path() -> str | None:
    """The extension's file in the installed SciPy (found without importing SciPy), or None."""
    try:
        spec = importlib.util.find_spec("scipy")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    for root in spec.submodule_search_locations:
        folder = os.path.join(root, "fft", "_pocketfft")
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            path = os.path.join(folder, "pypocketfft" + suffix)
            if os.path.isfile(path):
                return path
    return None


def _load_extension() -> ModuleType | None:
    """SciPy's pocketfft extension, loaded from its file without its parent packages (not
    entered in ``sys.modules``), or None when that does not work or it fails
    :func:`_works`."""
    path = _extension_path()
    if path is None:
        return None
    try:
        loader = importlib.machinery.ExtensionFileLoader(EXTENSION, path)
        spec = importlib.util.spec_from_file_location(EXTENSION, path, loader=loader)
        if spec is None:
            return None
        module = importlib.util.module_from_spec(spec)
        loader.exec_module(module)
    except Exception:  # any failure to load a private extension: use scipy.fft instead
        return None
    return module if _works(module) else None


def _works(module: Any) -> bool:
    """Whether ``module`` transforms a small array as :mod:`numpy.fft` does (to round-off):
    a guard against a SciPy whose private extension changed its arguments or their meaning."""
    rng = np.random.Generator(np.random.PCG64(20261218))  # fixed: the same check every time
    x = rng.standard_normal((6, 8))
    z = x + 1j * rng.standard_normal((6, 8))
    try:
        half = module.r2c(x, axes=_AXES, forward=True, inorm=_INORM, out=None, nthreads=_WORKERS)
        full = module.c2c(z.copy(), axes=_AXES, forward=True, inorm=_INORM, out=None,
                          nthreads=_WORKERS)  # fmt: skip
    except Exception:
        return False
    return bool(
        isinstance(half, np.ndarray) and half.shape == (6, 5)
        and np.allclose(half, np.fft.rfft2(x), rtol=1e-12, atol=1e-12)
        and isinstance(full, np.ndarray) and full.shape == (6, 8)
        and np.allclose(full, np.fft.fft2(z), rtol=1e-12, atol=1e-12)
    )  # fmt: skip


def _find() -> ModuleType | None:
    """The extension: SciPy's own when ``scipy.fft`` is imported already, else loaded from its
    file; None when neither serves."""
    imported = sys.modules.get(EXTENSION)
    return imported if imported is not None and _works(imported) else _load_extension()


def _pocketfft() -> ModuleType | None:
    """The extension to call (found once per process), or None to use :mod:`scipy.fft`."""
    global _loaded, _scipy_fft
    if _loaded is None and _scipy_fft is None:
        _loaded = _find()
        if _loaded is None:
            import scipy.fft

            _scipy_fft = scipy.fft
    return _loaded


def backend() -> str:
    """``"pocketfft"`` (SciPy's extension called directly) or ``"scipy.fft"``."""
    return "pocketfft" if _pocketfft() is not None else "scipy.fft"


def rfft2(x: NDArray[np.float64]) -> NDArray[np.complex128]:
    """``scipy.fft.rfft2(x)`` of a real 2-D float64 array: shape (M, N // 2 + 1)."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"rfft2 takes a 2-D array, got shape {x.shape}")
    module = _pocketfft()
    if module is None:
        assert _scipy_fft is not None
        return _scipy_fft.rfft2(x)
    return module.r2c(x, axes=_AXES, forward=True, inorm=_INORM, out=None, nthreads=_WORKERS)


def fft2_inplace(z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """``scipy.fft.fft2(z, overwrite_x=True)`` of a 2-D complex128 array: the transform. ``z``
    may be overwritten (it is with the extension: the result is ``z`` itself); use the returned
    array."""
    if not (isinstance(z, np.ndarray) and z.dtype == np.complex128 and z.ndim == 2):
        raise ValueError("fft2_inplace takes a 2-D complex128 array")
    module = _pocketfft()
    if module is None:
        assert _scipy_fft is not None
        return _scipy_fft.fft2(z, overwrite_x=True)
    return module.c2c(z, axes=_AXES, forward=True, inorm=_INORM, out=z, nthreads=_WORKERS)
