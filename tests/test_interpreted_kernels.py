"""Every kernel interpreted (its own Python function, run by CPython) against the same kernel
compiled by numba, bit for bit: the return value, every output and state array, over random
inputs with non-finite, zero and huge values mixed in (issue 17: a short run interprets the
kernels so that it never imports numba, and must give the bits a compiled run gives).

What could make the two differ, and where each is caught: a CPython operator that is not the
IEEE operation numba performs (``x**2`` is ``pow`` in CPython and ``x * x`` in numba: the law's
``sd * sd``), a ``math`` function that raises where numba returns NaN or inf (``sqrt`` of a
negative, ``cos`` of inf: the zero speeds and infinite inputs below), a division by zero in
Python floats (ZeroDivisionError, where numba gives inf), a numpy warning (an error under this
suite's ``filterwarnings``), and arguments the compiled dispatcher refuses but CPython would
take (``test_arguments_the_compiled_kernel_refuses_are_refused_alike``).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator

import numpy as np
import pytest

from testbed import arrays, loop_kernels
from testbed.environment import wind_kernel
from testbed.formation import law_kernel
from testbed.plants import fleet_kernel

SPECIAL = (np.nan, np.inf, -np.inf, 0.0, -0.0, 1e300, -1e300, 5e-324)


def _values(rng: np.random.Generator, shape, scale: float = 10.0, special: float = 0.05):
    """Normal values of ``scale``, about ``special`` of them replaced by :data:`SPECIAL`."""
    x = rng.normal(scale=scale, size=shape)
    mask = rng.random(shape) < special
    x[mask] = rng.choice(SPECIAL, size=int(mask.sum()))
    return x


def _same(a, b) -> bool:
    """The same bytes, except that where both are NaN their sign and payload may differ: when
    two NaNs meet in one operation IEEE 754 leaves open which one the result carries, and LLVM
    may swap the operands of a commutative multiply or add (so the compiled kernel itself does
    not fix it); a NaN stays a NaN either way, and stops the run at the loop's finiteness
    check."""
    if isinstance(a, np.ndarray):
        if a.shape != b.shape or a.dtype != b.dtype:
            return False
        if a.tobytes() == b.tobytes():
            return True
        if a.dtype.kind != "f":
            return False
        differ = a.view(np.uint64) != b.view(np.uint64)
        return bool(np.all(np.isnan(a[differ]) & np.isnan(b[differ])))
    return (a == b and type(a == b) is bool) or (a != a and b != b)


def _check(kernel_set: arrays.KernelSet, name: str, cases: Iterator[list[tuple]]) -> int:
    """Call kernel ``name`` compiled and interpreted on copies of each argument tuple; assert
    the same return value and the same bytes of every argument afterwards (outputs and states
    written, inputs untouched). Returns the number of calls."""
    return _run_steps(kernel_set, name, cases, ())


def _one(args: tuple) -> list[tuple]:
    return [args]


def test_the_interpreted_math_is_what_compiled_code_gets():
    """IEEE_MATH, the ``math`` of the interpreted kernels, against numba's ``math`` (libm), bit
    for bit, NaN signs included (one NaN operand at a time, so the result is well defined):
    at the special values where CPython raises (``sqrt(-1)``, ``cos(inf)``, ``asin(2)``) or
    computes its own result (``atan2`` of a NaN: CPython's +NaN, libm's the argument)."""
    from numba import njit

    unary = {"sqrt": lambda v: math.sqrt(v), "asin": lambda v: math.asin(v),
             "sin": lambda v: math.sin(v), "cos": lambda v: math.cos(v),
             "atan": lambda v: math.atan(v)}  # fmt: skip
    binary = {"atan2": lambda a, b: math.atan2(a, b), "copysign": lambda a, b: math.copysign(a, b)}
    rng = np.random.default_rng(0)
    x = np.concatenate([SPECIAL, [-np.nan, -1.0, 2.0, -2.0, 1.0, -1e-300], rng.normal(size=200),
                        rng.normal(size=50) * 1e6])  # fmt: skip
    y = np.concatenate([x[::-1], [0.0, -0.0, np.inf, -np.inf, np.nan, -np.nan]])[: len(x)]
    for name, func in unary.items():
        compiled = njit("float64(float64)", error_model="numpy")(func)
        ours = getattr(arrays.IEEE_MATH, name)
        got, want = [ours(v) for v in x], [compiled(v) for v in x]
        assert np.array(got).tobytes() == np.array(want).tobytes(), name
    for name, func in binary.items():
        compiled = njit("float64(float64, float64)", error_model="numpy")(func)
        ours = getattr(arrays.IEEE_MATH, name)
        got = [ours(a, b) for a, b in zip(x, y, strict=True)]
        want = [compiled(a, b) for a, b in zip(x, y, strict=True)]
        assert np.array(got).tobytes() == np.array(want).tobytes(), name
    assert all(type(getattr(arrays.IEEE_MATH, name)(0.5)) is np.float64 for name in unary)


# -- loop_kernels ------------------------------------------------------------------------------


def _middle_loop_cases(rng) -> Iterator[list[tuple]]:
    c = np.array([9.80665, 0.45, 18.0, 0.02, 0.1, 12.0, 26.0, 1000.0, 1500.0, 2000.0, 45.0,
                  -25.0, 20.0])  # fmt: skip
    for n in (1, 2, 3, 7):
        gains = np.abs(rng.normal(size=(3, 7))) + 0.01
        gains[:, 3], gains[:, 4], gains[:, 5] = -0.6, 0.7, 0.1  # lo, hi, dt
        state = np.zeros((3, 4, n))
        steps = []
        for step in range(12):
            special = 0.0 if step < 4 else 0.08
            vel = _values(rng, (n, 3), 20.0, special)
            if step == 5:
                vel[0] = 0.0  # zero speed: 0/0 in the course angles
            p_d = _values(rng, (n, 3), 20.0, special)
            if step == 6:
                p_d[0, :2] = 0.0  # a vertical p_d: 0/0 in the course rate
            s_d = np.abs(_values(rng, n, 18.0, special))
            args = (p_d, _values(rng, (n, 3), 1.0, special), s_d, _values(rng, n, 2.0, special),
                    vel, np.abs(_values(rng, n, 18.0, special)), _values(rng, n, 0.5, special),
                    _values(rng, n, 0.3, special), state, gains, c, np.empty((4, n)),
                    np.empty((n, 3)))  # fmt: skip
            steps.append(args)
        yield steps


def _run_steps(kernel_set, name, cases, state_indices) -> int:
    """As :func:`_check`, with the arrays at ``state_indices`` carried over between the steps
    of a case (the kernel's own state, advanced by each call)."""
    compiled, interpreted = kernel_set.compiled(name), kernel_set.interpreted(name)
    assert getattr(interpreted, "interpreted", False) and not hasattr(compiled, "interpreted")
    calls = 0
    for steps in cases:
        held_a = held_b = None
        for args in steps:
            a, b = list(copy.deepcopy(args)), list(copy.deepcopy(args))
            if held_a is not None:
                for k in state_indices:
                    a[k], b[k] = held_a[k], held_b[k]
            ra, rb = compiled(*a), interpreted(*b)
            assert ra == rb, (name, calls, ra, rb)
            for k, (x, y) in enumerate(zip(a, b, strict=True)):
                assert _same(x, y), (name, calls, k)
            held_a, held_b = a, b
            calls += 1
    return calls


def test_the_middle_loop_kernel_interpreted_is_bit_identical():
    rng = np.random.default_rng(1)
    assert _run_steps(loop_kernels.KERNEL_SET, "middle_loop_kernel", _middle_loop_cases(rng),
                      (8,)) == 48  # fmt: skip


def test_velocity_frames_and_difference_norms_interpreted_are_bit_identical():
    rng = np.random.default_rng(2)
    ks = loop_kernels.KERNEL_SET
    for n in (0, 1, 5, 40):
        vel = _values(rng, (n, 3), 20.0, 0.1)
        if n:
            vel[0] = 0.0
        _check(ks, "velocity_frames_kernel", iter([_one((vel, np.empty((n, 3, 3)),
                                                         np.empty(n)))]))  # fmt: skip
        a, b = _values(rng, (n, 3), 1e3, 0.1), _values(rng, (n, 3), 1e3, 0.1)
        _check(ks, "difference_norms_kernel", iter([_one((a, b, np.empty(n)))]))
    strided = _values(rng, (6, 4), 20.0, 0.1)[:, 1:]  # an "A"-layout input
    _check(ks, "velocity_frames_kernel", iter([_one((strided, np.empty((6, 3, 3)),
                                                     np.empty(6)))]))  # fmt: skip


def _bank_state(n: int):
    return (np.zeros(n, dtype=np.int64), np.zeros((n, 3)), np.zeros((n, 3, 3)),
            np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3, 3)), np.zeros((n, 3)),
            np.zeros((n, 3, 3)), np.zeros((n, 3, 3)))  # fmt: skip


def test_the_leader_estimator_bank_kernels_interpreted_are_bit_identical():
    rng = np.random.default_rng(3)
    ks = loop_kernels.KERNEL_SET
    n = 4
    bank_cases, leader_cases = [], []
    for special in (0.0, 0.1):
        steps = []
        state = _bank_state(n)
        for step in range(8):
            k = int(rng.integers(1, n + 1))
            rows = rng.permutation(n)[:k].astype(np.int64)
            if step == 7:
                rows = np.array([0, 0], dtype=np.int64)  # a repeated row: status 2
                k = 2
            dt = np.abs(_values(rng, k, 0.1, special))
            dt[rng.random(k) < 0.5] = 0.1  # the nominal period
            steps.append((rows, _values(rng, (k, 3), 100.0, special),
                          _values(rng, (k, 3), 18.0, special), dt, 0.1, 0.5, 0.1, *state,
                          np.empty((k, 3, 3))))  # fmt: skip
        bank_cases.append(steps)
        steps = []
        leader_t = np.full(n, -np.inf)
        for step in range(8):
            t = 0.1 * step
            t_send = t - np.abs(_values(rng, n, 0.3, special))
            t_send[rng.random(n) < 0.2] = np.nan  # never heard
            steps.append((t_send, _values(rng, (n, 3), 100.0, special),
                          _values(rng, (n, 3), 18.0, special), leader_t, t, 120.0,
                          bool(step % 2), 1.5 if step % 3 else np.inf, 0.1, 0.5, 0.1, *state,
                          np.empty(n), np.empty(n), np.empty((3, n, 3)),
                          np.empty((3, n, 3, 3)), np.empty((n, 3, 3))))  # fmt: skip
        leader_cases.append(steps)
    # tau = 0 and rows with a sample but no send time (leader_t = -inf, so the gap is not
    # finite and its spacing 0.0): a = 0 / (0 + 0), NaN compiled, a ZeroDivisionError in Python
    # floats
    state = _bank_state(n)
    state[0][:] = 1  # seen
    outputs = (np.empty(n), np.empty(n), np.empty((3, n, 3)), np.empty((3, n, 3, 3)),
               np.empty((n, 3, 3)))  # fmt: skip
    leader_cases.append([(np.full(n, 0.05), _values(rng, (n, 3), 100.0, 0.0),
                          _values(rng, (n, 3), 18.0, 0.0), np.full(n, -np.inf), 0.1, 120.0, True,
                          np.inf, 0.1, 0.5, 0.0, *state, *outputs)])  # fmt: skip
    state_bank = tuple(range(7, 16))
    assert _run_steps(ks, "bank_update_kernel", iter(bank_cases), state_bank) == 16
    state_leader = (3, *range(11, 20))
    assert _run_steps(ks, "leader_kernel", iter(leader_cases), state_leader) == 17


def test_the_snapshot_ins_gps_and_scatter_kernels_interpreted_are_bit_identical():
    rng = np.random.default_rng(4)
    ks = loop_kernels.KERNEL_SET
    for special in (0.0, 0.1):
        r, s, k = 3, 4, 7
        t_send = _values(rng, (r, s), 5.0, special)
        t_send[rng.random((r, s)) < 0.3] = np.inf if special else np.nan
        receivers = rng.integers(0, r, k)
        senders = rng.integers(0, s, k)
        for extrapolate, max_age in ((True, np.inf), (False, 0.5)):
            _check(ks, "snapshot_kernel", iter([_one((
                t_send, _values(rng, (r, s, 3), 100.0, special),
                _values(rng, (r, s, 3), 18.0, special), _values(rng, (r, s, 3), 1.0, special),
                _values(rng, (r, s), 5.0, special), receivers, senders, 3.0, extrapolate,
                max_age, np.empty((3, k, 3)), np.empty((3, k)), np.empty(k, dtype=np.bool_),
            ))]))  # fmt: skip
        bad = np.array([0, 9])  # a receiver out of range: -1, nothing written
        _check(ks, "snapshot_kernel", iter([_one((
            t_send, np.zeros((r, s, 3)), np.zeros((r, s, 3)), np.zeros((r, s, 3)),
            np.zeros((r, s)), bad, bad, 1.0, True, np.inf, np.zeros((3, 2, 3)),
            np.zeros((3, 2)), np.zeros(2, dtype=np.bool_),
        ))]))  # fmt: skip
        n = 5
        _check(ks, "ins_kernel", iter([_one((
            _values(rng, (n, 3), 100.0, special), _values(rng, (n, 3), 18.0, special),
            2.0, _values(rng, n, 1.0, special), rng.random(n) < 0.6,
            _values(rng, (n, 3), 2.0, special), _values(rng, (n, 3), 0.1, special),
            np.empty((n, 3)), np.empty((n, 3)),
        ))]))  # fmt: skip
        z = _values(rng, (n, 3), 1.0, special)
        steps = [(z, _values(rng, (n, 9), 1.0, special), _values(rng, 3, 1.0, special), 0.99,
                  0.14, 0.8, 0.6, np.abs(_values(rng, 3, 1.0, special)),
                  np.abs(_values(rng, 3, 0.5, special)), np.array([0.05, 0.0, 0.1]),
                  _values(rng, (n, 3), 100.0, special), _values(rng, (n, 3), 18.0, special),
                  np.empty((n, 3)), np.empty((n, 3))) for _ in range(5)]  # fmt: skip
        _run_steps(ks, "gps_fix_kernel", iter([steps]), (0,))
        values = _values(rng, 60, 10.0, 0.2)
        index = rng.integers(0, 9, 60)
        _check(ks, "scatter_max_kernel", iter([_one((np.full(9, -np.inf), index, values))]))
        _check(ks, "scatter_max_kernel", iter([_one((np.zeros(9), np.array([3, 12]),
                                                     values[:2]))]))  # fmt: skip


def test_the_turbulence_kernel_interpreted_is_bit_identical():
    rng = np.random.default_rng(5)
    ks = loop_kernels.KERNEL_SET
    fields = [np.ascontiguousarray(rng.normal(size=(size, size))) for size in (8, 16, 5)]
    for field in fields:
        field.flags.writeable = False
    sizes = np.array([8, 16, 5], dtype=np.int64)
    spacings = np.array([7.0, 3.5, 11.0])
    for special in (0.0, 0.0, 0.1):
        k = 6
        p = _values(rng, (k, 3), 500.0, special)
        _check(ks, "turbulence_kernel", iter([_one((p, 3.0, -2.0, 12.5, *fields, sizes,
                                                    spacings, np.empty((k, 3))))]))  # fmt: skip
    far = np.array([[-1e25, 0.0, 0.0]])  # beyond 2**62 cells: status 2
    _check(ks, "turbulence_kernel", iter([_one((far, 0.0, 0.0, 0.0, *fields, sizes, spacings,
                                                np.zeros((1, 3))))]))  # fmt: skip


# -- the law, the fleet's publish, the wind ---------------------------------------------------


def _law_inputs(rng):
    from test_law_kernel import _random_case

    law, states, nbrs, leader = _random_case(rng)
    _, constants = law._kernel_constants()
    n, m = law.d.shape
    inputs = (states.q, states.q_dot, states.s, states.R, states.v, nbrs.q, nbrs.q_dot,
              leader.q_g, leader.q_g_dot, leader.q_g_ddot, leader.R_g, leader.R_g_dot,
              leader.R_g_ddot)  # fmt: skip
    out = (np.empty((n, m)), np.empty((n, m)), np.empty((n, m)), np.empty((n, m)), np.empty(n),
           np.empty(n), np.empty(n), np.empty((n, m, m)), np.empty(n, dtype=np.bool_),
           np.empty(n, dtype=np.bool_))  # fmt: skip
    return inputs, constants, out


def test_the_law_kernel_interpreted_is_bit_identical():
    """Random formations (test_law_kernel's cases: limits, speeds near them, NaN q_g), then the
    same with non-finite values and zero speeds mixed into the states and signals. Many cases:
    CPython's ``sd**2`` (``pow``) differs from numba's (``sd * sd``) in about 1 of 1000 speeds,
    and this must see a few thousand."""
    rng = np.random.default_rng(6)
    ks = law_kernel.KERNEL_SET
    calls = 0
    for case in range(600):
        inputs, constants, out = _law_inputs(rng)
        if case % 3 == 2:
            mixed = [np.where(rng.random(a.shape) < 0.05, rng.choice(SPECIAL, size=a.shape), a)
                     for a in inputs]  # fmt: skip
            inputs = tuple(mixed)
        calls += _check(ks, "evaluate_kernel", iter([_one((*inputs, *constants, *out))]))
    assert calls == 600


def test_the_fleet_publish_kernel_interpreted_is_bit_identical():
    rng = np.random.default_rng(7)
    for n in (1, 3, 9):
        for special in (0.0, 0.15):
            raw = _values(rng, (n, 17), 30.0, special)
            raw[:, 15] = np.abs(raw[:, 15])  # h_agl mostly positive
            raw[:, 16] = (rng.random(n) < 0.2).astype(float)  # wow
            origin = np.abs(_values(rng, (6, n), 1e6, special))
            frozen = rng.random(n) < 0.3
            out = (np.empty((n, 3)), np.empty((n, 3)), np.empty(n))
            _check(fleet_kernel.KERNEL_SET, "publish_kernel",
                   iter([_one((raw, origin, frozen, *out))]))  # fmt: skip


def test_the_wind_kernel_interpreted_is_bit_identical():
    rng = np.random.default_rng(8)
    for k, n, rows, turbulence in ((3, 3, 1, True), (4, 2, 4, False), (5, 5, 5, True)):
        for special in (0.0, 0.15):
            sample = _values(rng, (k, 3), 2.0, special) if turbulence else np.zeros((0, 3))
            _check(wind_kernel.KERNEL_SET, "wind_kernel", iter([_one((
                _values(rng, (rows, 3), 8.0, special), _values(rng, 3, 1.0, special), sample,
                np.empty((k, 6)), np.empty((3, n))))]))  # fmt: skip


def test_every_kernel_is_covered_here():
    """A kernel added later must get a test above (and this list)."""
    declared = {name for ks in (loop_kernels.KERNEL_SET, law_kernel.KERNEL_SET,
                                fleet_kernel.KERNEL_SET, wind_kernel.KERNEL_SET)
                for name in ks.declared}  # fmt: skip
    assert declared == {
        "middle_loop_kernel", "velocity_frames_kernel", "difference_norms_kernel",
        "bank_update_kernel", "leader_kernel", "snapshot_kernel", "ins_kernel",
        "gps_fix_kernel", "scatter_max_kernel", "turbulence_kernel", "evaluate_kernel",
        "publish_kernel", "wind_kernel",
    }  # fmt: skip


@pytest.mark.parametrize("bad", ["float32", "list", "strided_output", "rank", "count"])
def test_arguments_the_compiled_kernel_refuses_are_refused_alike(bad):
    """The compiled dispatcher raises TypeError for an argument its signature does not take,
    and callers fall back on that (the law converts the inputs, e.g.); the interpreted kernel
    must refuse the same arguments, or the two paths would compute different things."""
    ks = loop_kernels.KERNEL_SET
    a, b, out = np.ones((4, 3)), np.zeros((4, 3)), np.empty(4)
    args = {"float32": (a.astype(np.float32), b, out), "list": (a.tolist(), b, out),
            "strided_output": (a, b, np.empty(8)[::2]),
            "rank": (a[None], b, out), "count": (a, b)}[bad]  # fmt: skip
    for kernel in (ks.compiled("difference_norms_kernel"),
                   ks.interpreted("difference_norms_kernel")):  # fmt: skip
        with pytest.raises(TypeError):
            kernel(*args)
