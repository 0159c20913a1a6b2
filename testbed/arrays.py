"""Two numpy idioms for the per-tick path, with the same results as the numpy functions they
replace but without their dispatch overhead (2-3 us a call on the small arrays of a formation,
measured on the CI machine; the loop makes dozens of such calls every control period).

- :func:`clamp` is ``np.clip`` (numpy defines clip as ``minimum(maximum(x, lo), hi)``);
- :func:`row_norms` is ``np.linalg.norm(v, axis=1)`` (which numpy computes as
  ``sqrt(add.reduce(v * v, axis=1))`` for real input), bit for bit.

And the switches of the kernels (:mod:`testbed.loop_kernels`, :mod:`testbed.formation.law_kernel`,
:mod:`testbed.plants.fleet_kernel`, :mod:`testbed.environment.wind_kernel`), all read from
``TESTBED_KERNELS`` in the environment at import:

- :data:`KERNELS`: whether the loop's blocks use the kernels or their numpy references;
- :func:`kernel_execution`: whether the kernels run compiled (numba) or interpreted (each
  kernel's own Python function, run by CPython: numba is then never imported), one choice per
  process; :class:`KernelSet` loads each kernel in that mode on its first access.

``TESTBED_KERNELS`` is ``auto`` (the default), ``kernel`` (compiled), ``python`` (interpreted)
or ``numpy`` (the references; the law's kernel, which ``TESTBED_LAW`` switches, still runs as
``auto`` decides). ``auto`` stays undecided until ``testbed run`` decides for its run, from the
run's length and size (:func:`kernels_for_run`); a process that never asks (batch workers,
``testbed bench``, a library user) runs compiled, as it always did.

Why interpreted runs give the same bits: the kernels are explicit scalar loops in float64, with
no ``fastmath`` (no reassociation, no fused multiply-add), so CPython running the same function
performs the same IEEE operations in the same order; the transcendental functions are the same
C library's (numba's ``math.sin`` lowers to a call of libm's ``sin``, as CPython's does), ``**``
with a float exponent is ``pow`` in both. What differs is only what happens at an exception:
CPython raises where numba (``error_model="numpy"``) returns inf or NaN, so the interpreted
kernels run with ``math`` replaced by :data:`IEEE_MATH` (the same libm results, and at a domain
error libm's own NaN, called through ctypes, instead of a ValueError), float arguments made
numpy float64 (whose division by zero is IEEE's, not a ZeroDivisionError) and numpy's
floating-point warnings off, as compiled code has none. ``tests/test_interpreted_kernels.py``
checks every kernel both ways, bit for bit, over random and non-finite inputs.
"""

from __future__ import annotations

import math
import os
import sys
import threading
from collections.abc import Callable
from types import FunctionType, SimpleNamespace
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def clamp(x: Array, lo: float | Array, hi: float | Array) -> Array:
    """``x`` limited to [lo, hi] elementwise (NaN stays NaN), as ``np.clip(x, lo, hi)``."""
    return np.minimum(np.maximum(x, lo), hi)


def row_norms(v: Array) -> Array:
    """Euclidean norm of each row of a real (n, k) array, as ``np.linalg.norm(v, axis=1)``."""
    return np.sqrt(np.add.reduce(v * v, axis=1))


_T = TypeVar("_T")


def frozen_from(cls: type[_T], **values: object) -> _T:
    """An instance of the frozen dataclass ``cls`` (one without ``__post_init__``, such as
    ``AgentStates``, ``LawOutput`` or a network ``StateSample``) with every field given in
    ``values``, set at once (its ``__init__`` sets them one by one through
    ``object.__setattr__``, a few times slower): the per-period constructor of the loop's
    blocks, which pass every field."""
    obj = object.__new__(cls)
    obj.__dict__.update(values)
    return obj


KERNEL_CHOICES = ("kernel", "numpy")
#: the values ``TESTBED_KERNELS`` takes (see the module docstring)
TESTBED_KERNELS_VALUES = ("auto", "kernel", "python", "numpy")
_ENV = os.environ.get("TESTBED_KERNELS", "auto").strip().lower() or "auto"
#: how the blocks outside the formation law (middle loop, leader estimator bank, GNSS/INS
#: estimate, neighbour table, fleet publish, wind) compute their per-period arithmetic:
#: ``"kernel"`` (default: the kernels, compiled or interpreted as :func:`kernel_execution`
#: says) or ``"numpy"``, the numpy reference code (``TESTBED_KERNELS=numpy``). Both give the
#: same bits. (An unknown ``TESTBED_KERNELS`` stays here, and :func:`use_kernels` refuses it.)
KERNELS = "kernel" if _ENV in ("auto", "kernel", "python") else _ENV


def use_kernels(choice: str | None = None) -> bool:
    """True when the kernels are to be used: ``choice`` (``"kernel"`` or ``"numpy"``), None for
    the default :data:`KERNELS`; ValueError for anything else."""
    choice = KERNELS if choice is None else choice
    if choice not in KERNEL_CHOICES:
        raise ValueError(
            f"unknown kernel choice {choice!r} (TESTBED_KERNELS or kernels=): "
            f"choose one of {', '.join(KERNEL_CHOICES)}"
        )
    return choice == "kernel"


# -- compiled or interpreted --------------------------------------------------------------------

EXECUTIONS = ("compiled", "python")
_execution: str | None = {"kernel": "compiled", "python": "python"}.get(_ENV)
"""The process's choice, or None while ``auto`` is undecided."""
_SETS: list[KernelSet] = []

#: What the interpreted kernels cost beyond the compiled ones, in CPU seconds per aircraft per
#: simulated second (the paper scenario's full stack: law, middle loop, estimator bank, sensing,
#: network, fleet, wind and turbulence kernels), and numba's fixed cost in a process that uses
#: the kernels (``import numba``, its set-up at the first kernel and each kernel's load from its
#: on-disk cache), in CPU seconds. Measured on the 2-core CI machine, same minute: ``testbed
#: bench``'s start-up rows give 4.2 ms per aircraft-second (``kernel_cost``) and 0.75 s
#: (``run_1s_compiled`` against ``run_1s``), ``scripts/profile_blocks.py`` 4.9 ms (3574 against
#: 2095 us per control period of the three aircraft), an earlier pair 5.5 ms and 0.85 s; see
#: docs/architecture.md, section 7.
INTERPRETED_S_PER_AIRCRAFT_S = 0.005
NUMBA_START_S = 0.8


def kernel_execution() -> str:
    """``"compiled"`` or ``"python"``: how this process runs the kernels. An ``auto`` nobody
    decided (:func:`kernels_for_run`) is decided here, for compiled, and stays so."""
    global _execution
    if _execution is None:
        _execution = "compiled"
    return _execution


def set_kernel_execution(mode: str) -> None:
    """Run the kernels ``mode`` (``"compiled"`` or ``"python"``) from now on in this process.
    Kernels already loaded in the other mode are dropped from their modules (a block built
    before keeps the one it holds: the bits are the same either way); ValueError for another
    mode."""
    global _execution
    if mode not in EXECUTIONS:
        raise ValueError(f"unknown kernel execution {mode!r}: choose one of {EXECUTIONS}")
    if mode != _execution:
        for kernel_set in _SETS:
            kernel_set.forget()
    _execution = mode


def interpreted_pays(duration_s: float, n_aircraft: int) -> bool:
    """True when a run of ``duration_s`` simulated seconds with ``n_aircraft`` aircraft (the
    followers, and the leader when it flies) is expected to finish sooner interpreted: its
    interpreted cost (:data:`INTERPRETED_S_PER_AIRCRAFT_S` a simulated aircraft-second) below
    numba's fixed cost (:data:`NUMBA_START_S`); with today's figures, below 160
    aircraft-seconds (a 53 s run of the paper's three aircraft). A cold numba cache (the first
    run after an install) would cost seconds more compiled, so the rule errs towards compiling."""
    return duration_s * max(n_aircraft, 1) * INTERPRETED_S_PER_AIRCRAFT_S < NUMBA_START_S


class KernelChoice:
    """How one run's kernels run (:func:`kernels_for_run`): a context manager that runs them
    ``mode`` (``"compiled"`` or ``"python"``) inside, and on exit gives the process back the
    choice it had before (undecided included), so that a process running several runs in turn
    (the tests call ``testbed run`` in-process) gets each run its own choice."""

    def __init__(self, mode: str) -> None:
        self.mode = mode
        self._previous: list[str | None] = []

    def __enter__(self) -> str:
        self._previous.append(_execution)
        set_kernel_execution(self.mode)
        return self.mode

    def __exit__(self, *exc: object) -> None:
        global _execution
        previous = self._previous.pop()
        if previous is None:  # undecided again: the next kernel loaded decides (compiled)
            for kernel_set in _SETS:
                kernel_set.forget()
            _execution = None
        else:
            set_kernel_execution(previous)


def _decide(duration_s: float, n_aircraft: int) -> str:
    if _ENV not in TESTBED_KERNELS_VALUES:
        raise ValueError(
            f"TESTBED_KERNELS={_ENV!r}: unknown; choose one of {', '.join(TESTBED_KERNELS_VALUES)}"
        )
    if _ENV in ("kernel", "python"):
        return "compiled" if _ENV == "kernel" else "python"
    return "python" if interpreted_pays(duration_s, n_aircraft) else "compiled"


def kernels_for_run(duration_s: float, n_aircraft: int) -> KernelChoice:
    """Decide ``auto`` for one run about to be assembled (``testbed run``): interpreted when
    :func:`interpreted_pays`, else compiled; an explicit ``TESTBED_KERNELS`` (``kernel``,
    ``python``) is kept. Returns the choice, to enter around the run's assembly and flight.
    ValueError (naming the variable) for an unknown ``TESTBED_KERNELS``, at once. The choice
    never changes a run's bits."""
    return KernelChoice(_decide(duration_s, n_aircraft))


def _libm() -> Any:
    """The C math library (the one numba's compiled kernels call), or None if not found."""
    import ctypes  # here: only a domain error in an interpreted kernel needs it
    import ctypes.util

    name = ctypes.util.find_library("m")
    try:
        lib = ctypes.CDLL(name) if name else ctypes.CDLL(None)
    except OSError:  # pragma: no cover - every POSIX system has one
        return None
    for fn in ("sqrt", "asin", "acos", "sin", "cos", "tan", "atan", "atan2", "pow", "exp",
               "log", "fmod"):  # fmt: skip
        f = getattr(lib, fn, None)
        if f is not None:
            f.restype = ctypes.c_double
            f.argtypes = (ctypes.c_double,) * (2 if fn in ("atan2", "pow", "fmod") else 1)
    return lib


_LIBM: Any = None
_F64 = np.float64


_OWN_SPECIAL_CASES = ("atan2", "pow", "fmod")
"""The ``math`` functions whose special values CPython computes itself instead of libm
(``math.atan2`` returns its own +NaN for a NaN argument, where libm returns that argument, sign
included): libm is called for those whenever an argument is not finite or is zero."""


def _ieee(name: str) -> Callable[..., np.float64]:
    """``math.NAME`` returning a numpy float64 (so that what follows divides as IEEE does), and
    at a domain error or overflow, where CPython raises, libm's own result (what compiled code
    gets from the same call); see :data:`_OWN_SPECIAL_CASES`."""
    exact = getattr(math, name)
    isfinite = math.isfinite

    def libm(*args: float) -> np.float64:
        global _LIBM
        if _LIBM is None:
            _LIBM = _libm()
        return _F64(getattr(_LIBM, name)(*(float(a) for a in args)))

    def call(*args: float) -> np.float64:
        try:
            return _F64(exact(*args))
        except (ValueError, OverflowError):
            return libm(*args)

    def call2(a: float, b: float) -> np.float64:
        if a == 0.0 or b == 0.0 or not (isfinite(a) and isfinite(b)):
            return libm(a, b)
        return _F64(exact(a, b))

    chosen = call2 if name in _OWN_SPECIAL_CASES else call
    chosen.__name__ = name
    return chosen


_MATH_AS_IS = ("pi", "e", "tau", "inf", "nan", "isfinite", "isnan", "isinf")
_MATH_IEEE = ("sqrt", "asin", "acos", "sin", "cos", "tan", "atan", "atan2", "pow", "exp", "log",
              "fmod", "copysign", "fabs")  # fmt: skip
#: ``math`` for the interpreted kernels (see the module docstring): the same functions, never
#: raising, returning numpy float64
IEEE_MATH = SimpleNamespace(
    **{name: getattr(math, name) for name in _MATH_AS_IS},
    **{name: _ieee(name) for name in _MATH_IEEE},
)

_TYPES = {
    # read-only inputs of any layout
    "F1": ("float64", 1, "A", True), "F2": ("float64", 2, "A", True),
    "F3": ("float64", 3, "A", True), "I1": ("int64", 1, "A", True),
    "I2": ("int64", 2, "A", True), "B1": ("boolean", 1, "A", True),
    "G2": ("float64", 2, "C", True),
    # outputs and states the caller owns: C-contiguous
    "O1": ("float64", 1, "C", False), "O2": ("float64", 2, "C", False),
    "O3": ("float64", 3, "C", False), "O4": ("float64", 4, "C", False),
    "OI1": ("int64", 1, "C", False), "OB1": ("boolean", 1, "C", False),
}  # fmt: skip
"""The array types a kernel signature names by code; scalars by numba's name (``float64``)."""


def numba_signature(spec: tuple[str, ...]) -> Any:
    """The numba signature of ``spec``: the return type, then each argument's (codes of
    :data:`_TYPES`, or numba scalar type names). Imports numba."""
    from numba import types as nt

    def one(code: str) -> Any:
        if code in _TYPES:
            dtype, ndim, layout, readonly = _TYPES[code]
            return nt.Array(getattr(nt, dtype), ndim, layout, readonly=readonly)
        return getattr(nt, code)

    return one(spec[0])(*(one(code) for code in spec[1:]))


_OPTIONS = {"error_model": "numpy", "nogil": True}
_OPTIONS_HELPER = {"error_model": "numpy"}


class KernelSet:
    """The kernels of one module, each a plain Python function with one signature, loaded on
    its first access as a module attribute (the module's ``__getattr__`` is :meth:`attribute`,
    PEP 562) in the process's :func:`kernel_execution`: compiled (numba ``njit`` of the
    signature, ``cache=True``: numba's on-disk cache next to the module, or in memory where
    nothing is writable) or interpreted (the function itself, see the module docstring). Once
    loaded, the module attribute is the kernel itself, so a call pays nothing for the laziness.

    Helpers the kernels call (``@kernels.helper``) are plain functions in the module until the
    first compilation binds numba dispatchers of them there (``inline="always"``: numba
    inlines them into the compiled kernels); the interpreted kernels call interpreted twins of
    the plain functions, in a namespace of their own."""

    def __init__(self, module: str) -> None:
        self.module = module
        self.declared: dict[str, tuple[Callable[..., Any], tuple[str, ...]]] = {}
        self.helpers: list[Callable[..., Any]] = []
        self._compiled: dict[str, Any] = {}
        self._interpreted: dict[str, Callable[..., Any]] | None = None
        self._registered = False
        self._lock = threading.RLock()
        _SETS.append(self)

    def kernel(self, spec: tuple[str, ...]) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
        """Declare the decorated function a kernel of signature ``spec`` (see
        :func:`numba_signature`). The caller unbinds the name from its module afterwards
        (:meth:`unbind`), so that the first access goes through :meth:`attribute`."""

        def declare(func: Callable[..., Any]) -> Callable[..., Any]:
            self.declared[func.__name__] = (func, spec)
            return func

        return declare

    def helper(self, func: Callable[..., Any]) -> Callable[..., Any]:
        """Declare ``func`` a helper the kernels call (inlined when compiled)."""
        self.helpers.append(func)
        return func

    def unbind(self, namespace: dict[str, Any]) -> None:
        """Remove the declared kernels from the module ``namespace`` (its ``globals()``)."""
        for name in self.declared:
            namespace.pop(name, None)

    def compiled(self, name: str) -> Any:
        """Kernel ``name`` compiled by numba (loaded from its cache, or compiled, once)."""
        with self._lock:
            if name not in self._compiled:
                from numba import njit

                if not self._registered:  # the helpers, bound where the kernels look
                    namespace = vars(sys.modules[self.module])
                    for helper in self.helpers:
                        namespace[helper.__name__] = njit(
                            cache=True, inline="always", **_OPTIONS_HELPER
                        )(helper)
                    self._registered = True
                func, spec = self.declared[name]
                signature = numba_signature(spec)
                try:
                    self._compiled[name] = njit(signature, cache=True, **_OPTIONS)(func)
                except RuntimeError:  # no writable cache location: compile in memory
                    self._compiled[name] = njit(signature, cache=False, **_OPTIONS)(func)
            return self._compiled[name]

    def interpreted(self, name: str) -> Callable[..., Any]:
        """Kernel ``name`` as CPython runs it: its own code, with :data:`IEEE_MATH` for
        ``math``, the helpers' interpreted twins, float arguments as numpy float64 and numpy's
        floating-point warnings off during the call."""
        with self._lock:
            if self._interpreted is None:
                self._interpreted = self._build_interpreted()
            return self._interpreted[name]

    def _build_interpreted(self) -> dict[str, Callable[..., Any]]:
        namespace = dict(vars(sys.modules[self.module]))
        namespace["math"] = IEEE_MATH
        for func in [*self.helpers, *(f for f, _ in self.declared.values())]:
            twin = FunctionType(func.__code__, namespace, func.__name__, func.__defaults__,
                                func.__closure__)  # fmt: skip
            twin.__qualname__ = func.__qualname__
            twin.__doc__ = func.__doc__
            namespace[func.__name__] = twin
        return {name: _interpreted_call(namespace[name], spec)
                for name, (_, spec) in self.declared.items()}  # fmt: skip

    def get(self, name: str) -> Any:
        """Kernel ``name`` in the process's :func:`kernel_execution`."""
        if kernel_execution() == "python":
            return self.interpreted(name)
        return self.compiled(name)

    def attribute(self, name: str) -> Any:
        """The module's ``__getattr__``: kernel ``name``, loaded now and bound in the module;
        AttributeError for a name that is not a kernel."""
        if name not in self.declared:
            raise AttributeError(f"module {self.module!r} has no attribute {name!r}")
        kernel = self.get(name)
        vars(sys.modules[self.module])[name] = kernel
        return kernel

    def loaded(self) -> set[str]:
        """The kernels bound in the module so far (in the current mode)."""
        namespace = vars(sys.modules[self.module])
        return {name for name in self.declared if name in namespace}

    def forget(self) -> None:
        """Unbind the loaded kernels (the mode changes: the next access loads the other)."""
        self.unbind(vars(sys.modules[self.module]))


_DTYPES = {"float64": np.dtype(np.float64), "int64": np.dtype(np.int64),
           "boolean": np.dtype(np.bool_)}  # fmt: skip


def _argument_check(code: str) -> tuple[Any, int, bool] | str:
    """(dtype, ndim, C-contiguous required) of an array code, or the scalar type's name."""
    if code in _TYPES:
        dtype, ndim, layout, _ = _TYPES[code]
        return _DTYPES[dtype], ndim, layout == "C"
    return code


def _interpreted_call(func: Callable[..., Any], spec: tuple[str, ...]) -> Callable[..., Any]:
    """``func`` called as its compiled twin would be: TypeError for an argument its signature
    does not take (an array of another dtype, rank or layout, a list; numba's dispatcher
    refuses those too, so a caller's fallback runs alike), float arguments as numpy float64,
    and numpy's floating-point warnings off."""
    checks = tuple(_argument_check(code) for code in spec[1:])
    n_args, ndarray, f64 = len(checks), np.ndarray, _F64

    def kernel(*args: Any) -> Any:
        if len(args) != n_args:
            raise TypeError(f"{func.__name__}: {len(args)} arguments, {n_args} expected")
        converted = []
        for k, (arg, check) in enumerate(zip(args, checks, strict=True)):
            if type(check) is tuple:
                if not (isinstance(arg, ndarray) and arg.dtype == check[0]
                        and arg.ndim == check[1]
                        and (not check[2] or arg.flags.c_contiguous)):  # fmt: skip
                    raise TypeError(f"{func.__name__}: argument {k} does not match {spec[k + 1]}")
                converted.append(arg)
            elif check == "float64":
                if not isinstance(arg, (float, int, np.floating, np.integer)):
                    raise TypeError(f"{func.__name__}: argument {k} is not a number")
                converted.append(f64(arg))
            else:  # boolean
                if not isinstance(arg, (bool, np.bool_)):
                    raise TypeError(f"{func.__name__}: argument {k} is not a boolean")
                converted.append(arg)
        with np.errstate(all="ignore"):
            return func(*converted)

    kernel.__name__ = func.__name__
    kernel.__qualname__ = func.__qualname__
    kernel.__doc__ = func.__doc__
    kernel.__wrapped__ = func  # type: ignore[attr-defined]
    kernel.interpreted = True  # type: ignore[attr-defined]
    return kernel
