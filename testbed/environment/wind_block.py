"""Wind on the JSBSim aircraft: steady wind with shear, 1-cosine gusts and turbulence, as a block
of :mod:`testbed.sim` (``plant: jsbsim``).

At its rate (``rates_hz.wind``, 20 Hz by default) the block evaluates, for every aircraft of the
fleet (followers and a flying leader), the steady wind at its height above the ground (the
origin's altitude is the ground) and writes it to JSBSim's ``atmosphere/wind-*-fps``; the
1-cosine gusts plus the coherent turbulence field sampled at its position go to
``atmosphere/gust-*-fps`` (which JSBSim adds to the steady wind and does not overwrite).
JSBSim's own Dryden turbulence (``model: dryden``) is configured once per aircraft at the start
with its own seed and runs inside the FDM; the block then only reads it back for the record.
Between firings the wind is held, like every block output.

The arithmetic of a step (the gusts added to the field's sample, ft/s for the FDMs, the
recorded columns) is one compiled call (:mod:`testbed.environment.wind_kernel`, the same bits
as the numpy code kept as the reference) unless ``kernels="numpy"``; what it costs is the 18
property writes, the field's sample and the dispatch (benchmarks/plant_cost.py).

Frames: NED (E), m/s; JSBSim takes ft/s. ``columns.wind`` gets the total wind at each follower
(``wind_n_mps``, ``wind_e_mps``, ``wind_d_mps``). The FDMs' wind properties are written through
the handle ``fleet.properties`` (the aircraft the assembly hands over), not the bus.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from testbed import bus as keys
from testbed.arrays import use_kernels
from testbed.environment.turbulence import TURB_NED, CoherentTurbulenceField
from testbed.environment.wind import WindModel
from testbed.sim import Bus
from testbed.units import FT

Array = NDArray[np.float64]
WIND = ("atmosphere/wind-north-fps", "atmosphere/wind-east-fps", "atmosphere/wind-down-fps")
GUST = ("atmosphere/gust-north-fps", "atmosphere/gust-east-fps", "atmosphere/gust-down-fps")


class WindBlock:
    """Writes each aircraft's wind into its FDM at ``period_ticks``."""

    name = "wind"
    at_end = True  # the record's last sample sees the wind too
    inputs = (keys.AIRCRAFT,)
    outputs = (keys.columns("wind"),)
    handles = ("fleet.properties",)

    def __init__(
        self,
        aircraft: list,
        n_followers: int,
        model: WindModel,
        field: CoherentTurbulenceField | None,
        dryden: bool,
        period_ticks: int,
        kernels: str | None = None,
    ) -> None:
        """``kernels``: ``"kernel"`` or ``"numpy"`` (None: :data:`testbed.arrays.KERNELS`), how
        a step computes the values it writes and records (the same bits either way; with
        ``dryden`` the numpy code always)."""
        self.aircraft = aircraft
        self.n = n_followers
        self.model = model
        self.field = field
        self.dryden = dryden
        self.period_ticks = period_ticks
        managers = [a.fdm.get_property_manager() for a in aircraft]
        # one flat list of bound setters: per aircraft the three wind then the three gust axes
        self._setters = [pm.get_node(p, False).set_double_value for pm in managers
                         for p in (*WIND, *GUST)]  # fmt: skip
        self._turb_nodes = [[pm.get_node(p, False) for p in TURB_NED] for pm in managers]
        self._last_tick = -1
        self._columns: dict[str, Array] = {}
        self._key = keys.columns(self.name)
        self._kernel: Callable | None = None
        if use_kernels(kernels) and not dryden:  # loaded (or compiled) now, not in a period
            from testbed.environment.wind_kernel import wind_kernel  # numba: imported here

            self._kernel = wind_kernel
        self._calm = np.zeros(3)  # gust_at(t) without gusts
        self._calm.flags.writeable = False
        self._no_sample = np.empty((0, 3))

    def step(self, tick: int, t: float, bus: Bus) -> str | None:
        pos = bus[keys.AIRCRAFT].position_m
        k = len(pos)
        model = self.model
        # JSBSim takes the steady wind and the gusts apart (it adds them itself). Without shear
        # the steady wind is the same for every aircraft (``steady_at`` scales it by exactly 1):
        # then it stays one (3,) row, as the gusts do without a turbulence field.
        steady = model.steady_ned if model.shear is None else model.steady_at(-pos[:, 2])
        gust = model.gust_at(t) if model.gusts else self._calm
        if self._kernel is not None:
            # the numpy code below in one compiled call (wind_kernel), the field's sample aside
            sample = self._no_sample if self.field is None else self.field.sample(pos, t)
            fps, columns = np.empty((k, 6)), np.empty((3, self.n))
            two_d = steady if steady.ndim == 2 else steady[None]
            if self._kernel(two_d, gust, sample, fps, columns) == 0:
                if tick != self._last_tick:
                    for setter, value in zip(self._setters, fps.ravel().tolist(), strict=True):
                        setter(value)
                    self._last_tick = tick
            else:  # shapes the kernel does not take: the reference says what is wrong
                columns = self._step_numpy(tick, steady, gust, pos, t)
        else:
            columns = self._step_numpy(tick, steady, gust, pos, t)
        extra = bus[self._key] = self._columns
        extra["wind_n_mps"], extra["wind_e_mps"], extra["wind_d_mps"] = columns
        return None

    def _step_numpy(self, tick: int, steady: Array, gust: Array, pos: Array, t: float) -> Array:
        """The reference of :meth:`step` (and its code with ``dryden``): writes the FDMs at a
        new tick, returns the (3, n) columns."""
        k = len(pos)
        if self.field is not None:
            gust = gust + self.field.sample(pos, t)
        if tick != self._last_tick:
            # per aircraft the three wind then the three gust axes, in ft/s
            wind_rows = [steady.tolist()] * k if steady.ndim == 1 else steady.tolist()
            gust_rows = [gust.tolist()] * k if gust.ndim == 1 else gust.tolist()
            setters = iter(self._setters)
            for wind_row, gust_row in zip(wind_rows, gust_rows, strict=True):
                for value in wind_row:
                    next(setters)(value / FT)
                for value in gust_row:
                    next(setters)(value / FT)
            self._last_tick = tick
        total = steady + gust
        if total.ndim == 1:
            total = np.broadcast_to(total, (k, 3))
        if self.dryden:
            turb = np.array([[node.get_double_value() * FT for node in nodes]
                             for nodes in self._turb_nodes])  # fmt: skip
            total = total + turb
        return total[: self.n].T.copy()
