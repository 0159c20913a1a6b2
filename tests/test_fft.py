"""testbed.environment.fft: SciPy's pocketfft called directly gives scipy.fft's bits, without
importing scipy.fft, and falls back to scipy.fft when the extension cannot serve.

The reference is scipy.fft itself (the library the turbulence field was defined with); a wrong
normalisation, direction or axis order, or a transform that is not in place, changes bits."""

from __future__ import annotations

import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import scipy.fft

from testbed.environment import fft
from testbed.environment.turbulence import (
    _AMPLITUDES,
    _FIELDS,
    CoherentTurbulenceField,
    MilSpecParams,
)

SHAPES = [(64, 64), (512, 512), (1024, 1024), (48, 80), (7, 9)]


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a).view(np.uint64)


@pytest.fixture
def reload_backend(monkeypatch):
    """Forget the loaded backend (and restore it after the test)."""
    monkeypatch.setattr(fft, "_loaded", None)
    monkeypatch.setattr(fft, "_scipy_fft", None)
    return monkeypatch


@pytest.mark.parametrize("shape", SHAPES)
def test_transforms_are_scipy_fft_bit_for_bit(shape):
    rng = np.random.default_rng(sum(shape))
    x = rng.standard_normal(shape)
    assert np.array_equal(_bits(fft.rfft2(x)), _bits(scipy.fft.rfft2(x)))
    z = np.empty(shape, dtype=complex)
    z.real, z.imag = rng.standard_normal(shape), rng.standard_normal(shape)
    expected = scipy.fft.fft2(z.copy(), overwrite_x=True)
    out = fft.fft2_inplace(z)
    assert np.array_equal(_bits(out), _bits(expected))
    assert out is z  # in place: the synthesis holds one n x n complex array, not two


def test_the_extension_serves_without_scipy_fft_in_a_fresh_process():
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from testbed.environment import fft\n"
        "fft.fft2_inplace(np.ones((8, 8), dtype=complex)); fft.rfft2(np.ones((8, 8)))\n"
        "print(fft.backend(), 'scipy.fft' in sys.modules, 'scipy.special' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["pocketfft", "False", "False"]


def test_the_extension_is_found_in_scipys_own_folder(monkeypatch):
    path = fft._extension_path()
    assert path is not None and Path(path).is_file()
    assert Path(path).parent == Path(scipy.fft.__file__).parent / "_pocketfft"
    assert fft._load_extension() is not None
    monkeypatch.setattr(fft, "_extension_path", lambda: None)
    assert fft._load_extension() is None


def test_without_the_extension_scipy_fft_gives_the_same_bits(reload_backend):
    rng = np.random.default_rng(3)
    x, z = rng.standard_normal((32, 16)), rng.standard_normal((32, 16)) + 0j
    direct = fft.rfft2(x), fft.fft2_inplace(z.copy())
    assert fft.backend() == "pocketfft"
    reload_backend.setattr(fft, "_loaded", None)
    reload_backend.setattr(fft, "_find", lambda: None)
    assert fft.backend() == "scipy.fft"
    assert np.array_equal(_bits(fft.rfft2(x)), _bits(direct[0]))
    assert np.array_equal(_bits(fft.fft2_inplace(z.copy())), _bits(direct[1]))


def test_an_extension_that_changed_meaning_is_not_used():
    real = fft._pocketfft()
    assert real is not None

    def inverse_c2c(a, axes, forward, inorm, out, nthreads):  # forward flag ignored: wrong
        return real.c2c(a, axes=axes, forward=False, inorm=inorm, out=out, nthreads=nthreads)

    swapped = types.SimpleNamespace(r2c=real.r2c, c2c=inverse_c2c)

    def renamed_r2c(a, **kwargs):  # an argument renamed: the keywords no longer fit
        raise TypeError("r2c(): incompatible function arguments")

    renamed = types.SimpleNamespace(r2c=renamed_r2c, c2c=real.c2c)
    assert fft._works(real)
    assert not fft._works(swapped)
    assert not fft._works(renamed)


def test_a_turbulence_field_is_the_same_with_either_backend(reload_backend):
    params = MilSpecParams(1.06, 1.06, 0.77, 263.0, 263.0, 100.0)

    def field():
        _FIELDS.clear()  # synthesise, do not take a remembered field or spectrum
        _AMPLITUDES.clear()
        rng = np.random.default_rng(11)
        return CoherentTurbulenceField(params, rng, [5.0, 0.0, 0.0], 2400.0, 16.0, "numpy")

    direct = field()
    assert fft.backend() == "pocketfft"
    reload_backend.setattr(fft, "_loaded", None)
    reload_backend.setattr(fft, "_find", lambda: None)
    via_scipy = field()
    assert fft.backend() == "scipy.fft"
    for a, b in zip(direct._fields, via_scipy._fields, strict=True):
        assert np.array_equal(_bits(a), _bits(b))


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="2-D"):
        fft.rfft2(np.ones(8))
    with pytest.raises(ValueError, match="complex128"):
        fft.fft2_inplace(np.ones((8, 8)))
