"""``testbed companion``'s controller stack loads every kernel when it is built, none inside a
control period: with a cold numba cache (the first flight after an install) a kernel loaded on
first use compiles for seconds inside the first period, the vehicles' stamps queue unread, and
the companion stops itself ("sent no state for 17 s"). Bug caught: a kernel (the law's, the
velocity frames') left to load on its first use."""

from __future__ import annotations

import numpy as np
import pytest

from testbed import bus as keys
from testbed import loop_kernels, so_m
from testbed.arrays import KernelSet
from testbed.build import load_and_build
from testbed.environment.network import StateCodec
from testbed.flightline.companion_stack import ControllerStack
from testbed.formation import law_kernel


def test_no_kernel_is_loaded_inside_a_control_period(monkeypatch: pytest.MonkeyPatch) -> None:
    # as in a fresh process: nothing loaded yet (earlier tests may have loaded them here)
    for kernel_set in (law_kernel.KERNEL_SET, loop_kernels.KERNEL_SET):
        kernel_set.forget()
    monkeypatch.setattr(so_m, "_KERNEL", [None])  # its process-wide slot, empty
    built = load_and_build("paper_2019_rectangle", [], 1)
    stack = ControllerStack(built)
    loads: list[str] = []
    get = KernelSet.get
    monkeypatch.setattr(KernelSet, "get", lambda self, name: loads.append(name) or get(self, name))
    n = stack.n
    position = np.array([[-40.0, 20.0 * k, -100.0] for k in range(n)])
    velocity = np.tile([18.0, 0.0, 0.0], (n, 1))
    euler = np.zeros((n, 3))
    codec = StateCodec(stack.origin)
    for tick, t in ((0, 0.0), (stack.control_ticks, stack.period_s)):
        leader = codec.encode_fields(n + 1, t, [0.0, 0.0, -100.0], [18.0, 0.0, 0.0],
                                     [0.0, 0.0, 0.0])  # fmt: skip
        for receiver in range(n):
            stack.network.post(receiver, n, leader)
        stack.step(tick, t, position, velocity, euler, np.full(n, 18.0))
    assert keys.LAW in stack.bus and np.isfinite(stack.bus[keys.MIDDLE_LOOP].pwm).all()
    assert loads == []
