"""Atmospheric turbulence: MIL-F-8785C Dryden parameters, JSBSim's internal Dryden model, and a
spatially coherent frozen turbulence field shared by a whole formation.

Sources (paraphrased in /work/shared/reference/environment_facts.md, cited as "facts §x"):
MIL-F-8785C low-altitude scale lengths and intensities (facts §1.3-1.4), JSBSim FGWinds (facts
§1.5), two-point correlations of the Dryden spectra and the frozen-field (Taylor) hypothesis
(facts §1.6), recommended defaults (facts §4).

Frames and units: SI (m, m/s, s) unless a name says otherwise; vectors in the local NED frame E.
Gust components u, v, w: u is along the mean wind (the direction the air moves toward; north if
calm), v is horizontal and 90 deg clockwise from u seen from above (so u, v, down is
right-handed; v = east for a north wind axis), w is down.

JSBSim 1.3.3 quirks found while writing this module (see :func:`configure_jsbsim_dryden`):

- The model uses the altitude above *sea level* (Propagate AltitudeASL), not AGL (facts §1.5).
  Over the paper scenario's 300 m terrain at 100 m AGL it flies at 400 m ASL = 1312 ft, inside
  its 1000-2000 ft blend to the medium-altitude model: sigma_u = sigma_v = sigma_w = 1.18 m/s and
  L = 376 m for light turbulence, against MIL-F-8785C's 1.06 / 1.06 / 0.77 m/s and
  263 / 263 / 100 m at 100 m AGL (see :func:`jsbsim_milspec_params`).
- ``run_ic`` with the turbulence on turns the whole state into NaN (RunIC steps the models with
  dt = 0 and the Dryden filters divide by dt): enable turbulence after the last ``run_ic``.
- ``atmosphere/randomseed`` replaces FGWinds' generator at once when written; ``run_ic`` does not
  reset it, and no numbers are drawn while the severity is 0. It is stored in a C ``int``:
  seeds >= 2**31 silently become INT_MIN.
- The gust axes follow ``psiw``, which Run() recomputes from the steady wind only when its north
  component is non-zero (a pure east/west wind keeps the old psiw). In calm air the initial
  conditions leave a round-off steady wind (~1e-14 ft/s) whose random direction then sets the
  axes. And (u, v) are rotated as N = cos(psiw) u + sin(psiw) v, E = -sin(psiw) u + cos(psiw) v
  (FGWinds.cpp), which puts u along the wind only for winds along the north-south line.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from testbed.arrays import use_kernels
from testbed.environment import fft
from testbed.units import FT

if TYPE_CHECKING:
    import jsbsim

Array = NDArray[np.float64]

# Mean wind speed at 20 ft (6 m) AGL, W20, in m/s: light, moderate, severe = 15, 30, 45 kt
# (MIL-F-8785C; facts §1.3 and recommended defaults §4.1).
LEVELS: dict[str, float] = {"light": 7.7, "moderate": 15.4, "severe": 23.2}

# JSBSim's milspec severity (probability-of-exceedance curve index of MIL-F-8785C Fig. 7) for
# the same levels: 1e-2, 1e-3, 1e-5 (FGWinds.h; facts §1.3, §1.5). Index 0 disables turbulence.
JSBSIM_SEVERITY: dict[str, int] = {"light": 3, "moderate": 4, "severe": 6}

# MIL-F-8785C Fig. 7 as tabulated in JSBSim's FGWinds.cpp (facts §1.3): sigma in ft/s for each
# exceedance curve (rows 1-7) against altitude in ft; used above 1000 ft.
_POE_ALT_FT = np.array([500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0])
_POE_SIGMA_FPS = np.array([
    [3.2, 2.2, 1.5, 0.0, 0.0, 0.0, 0.0],
    [4.2, 3.6, 3.3, 1.6, 0.0, 0.0, 0.0],
    [6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4],
    [8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0],
    [11.8, 13.0, 16.0, 15.1, 11.6, 9.7, 8.1],
    [15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0],
    [18.7, 21.5, 28.4, 30.2, 30.7, 31.0, 25.2],
])  # fmt: skip

LOW_ALTITUDE_MAX_M = 1000.0 * FT  # the MIL-F-8785C low-altitude model holds below 1000 ft


@dataclass(frozen=True)
class MilSpecParams:
    """Dryden turbulence intensities (m/s) and scale lengths (m) of the three gust components
    (u along the mean wind, v across it, w down; see the module docstring)."""

    sigma_u: float
    sigma_v: float
    sigma_w: float
    L_u: float
    L_v: float
    L_w: float


def milspec_low_altitude(height_agl_m: float, w20_mps: float) -> MilSpecParams:
    """MIL-F-8785C low-altitude Dryden parameters at ``height_agl_m`` (m AGL) for a mean wind
    ``w20_mps`` (m/s) at 20 ft AGL (facts §1.3): with h in ft, clipped to >= 10 ft,

    - L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 (ft);
    - sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4.

    At 100 m AGL, light (W20 = 7.7 m/s): sigma_w = 0.77, sigma_u = sigma_v = 1.063 m/s (the
    facts sheet rounds it to 1.07), L_u = L_v = 263 m, L_w = 100 m (facts §1.4, §4.1). Raises
    ValueError above 1000 ft (304.8 m), where the low-altitude model no longer applies.
    """
    if not (math.isfinite(height_agl_m) and height_agl_m <= LOW_ALTITUDE_MAX_M):
        raise ValueError(
            f"height {height_agl_m} m AGL is outside the MIL-F-8785C low-altitude model "
            f"(below {LOW_ALTITUDE_MAX_M:.1f} m = 1000 ft)"
        )
    if not (math.isfinite(w20_mps) and w20_mps >= 0.0):
        raise ValueError(f"W20 must be finite and >= 0 m/s, got {w20_mps}")
    return _low_altitude(height_agl_m / FT, w20_mps)


def _low_altitude(h_ft: float, w20_mps: float) -> MilSpecParams:
    """The MIL-F-8785C low-altitude formulas with h in ft (clipped to >= 10 ft)."""
    h_ft = max(h_ft, 10.0)
    k = 0.177 + 0.000823 * h_ft
    l_u = h_ft / k**1.2 * FT
    sigma_w = 0.1 * w20_mps
    sigma_u = sigma_w / k**0.4
    return MilSpecParams(sigma_u, sigma_u, sigma_w, l_u, l_u, h_ft * FT)


def jsbsim_milspec_params(altitude_asl_m: float, w20_mps: float, severity: int) -> MilSpecParams:
    """The Dryden parameters JSBSim 1.3.3's "Milspec"/"Tustin" turbulence uses (FGWinds.cpp
    Turbulence(); facts §1.5): the altitude is **above sea level**, in ft, clipped to >= 10 ft;

    - h <= 1000 ft: MIL-F-8785C low altitude (:func:`milspec_low_altitude` with h ASL);
    - 1000 < h <= 2000 ft: L_u = L_w = 1000 + 0.75 (h - 1000) ft and sigma_u = sigma_w blended
      linearly from 0.1 W20 at 1000 ft to the exceedance curve ``severity`` at 2000 ft;
    - h > 2000 ft: L = 1750 ft and sigma from the exceedance table.

    The Tustin v filter uses sigma_u and L_u (so sigma_v = sigma_u, L_v = L_u). ``severity`` 0
    gives zero intensities (turbulence off).
    """
    if not (isinstance(severity, int | np.integer) and 0 <= severity <= 7):
        raise ValueError(f"JSBSim severity must be an integer 0..7, got {severity!r}")
    h_ft = max(altitude_asl_m / FT, 10.0)
    if not math.isfinite(h_ft) or h_ft > _POE_ALT_FT[-1]:
        raise ValueError(f"altitude {altitude_asl_m} m ASL is outside 0..35000 ft")
    w20_fps = w20_mps / FT
    if h_ft <= 1000.0:
        p = _low_altitude(h_ft, w20_mps)
        l_u, l_w, s_u, s_w = p.L_u, p.L_w, p.sigma_u, p.sigma_w
    else:
        poe = float(np.interp(h_ft, _POE_ALT_FT, _POE_SIGMA_FPS[severity - 1])) if severity else 0.0
        if h_ft <= 2000.0:
            frac = (h_ft - 1000.0) / 1000.0
            l_ft = 1000.0 + frac * 750.0
            s_fps = 0.1 * w20_fps + frac * (poe - 0.1 * w20_fps)
        else:
            l_ft, s_fps = 1750.0, poe
        l_u = l_w = l_ft * FT
        s_u = s_w = s_fps * FT
    if severity == 0:
        s_u = s_w = 0.0
    return MilSpecParams(s_u, s_u, s_w, l_u, l_u, l_w)


# -- JSBSim's internal turbulence -------------------------------------------------------------

TURB_TYPE = "atmosphere/turb-type"
TURB_W20 = "atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"
TURB_SEVERITY = "atmosphere/turbulence/milspec/severity"
TURB_SEED = "atmosphere/randomseed"
WIND_NED = ("atmosphere/wind-north-fps", "atmosphere/wind-east-fps", "atmosphere/wind-down-fps")
WIND_PSI = "atmosphere/psiw-rad"
TURB_NED = ("atmosphere/turb-north-fps", "atmosphere/turb-east-fps", "atmosphere/turb-down-fps")
TUSTIN = 4  # FGWinds::tType {ttNone, ttStandard, ttCulp, ttMilspec, ttTustin} (facts §1.5)
_CALM_FPS = 1e-6  # a steady wind below this is initial-condition round-off


def _catalog(fdm: jsbsim.FGFDMExec) -> dict[str, str]:
    out = {}
    for line in fdm.query_property_catalog("atmosphere/").splitlines():
        name, _, flags = line.strip().partition(" ")
        out[name] = flags.strip("()")
    return out


def _write(fdm: jsbsim.FGFDMExec, name: str, value: float, tol: float = 0.0) -> None:
    """Write a property and read it back: JSBSim 1.3.3 ignores writes to read-only properties
    (and clamps or converts some), so a silent failure becomes an error here."""
    fdm[name] = value
    got = float(fdm[name])
    if not abs(got - value) <= tol * max(1.0, abs(value)):
        raise RuntimeError(f"JSBSim did not take {name} = {value} (reads back {got})")


def configure_jsbsim_dryden(
    fdm: jsbsim.FGFDMExec, w20_mps: float, severity: int | str, seed: int
) -> None:
    """Switch on JSBSim's internal Dryden turbulence on one FGFDMExec: type 4 (Tustin, the full
    second-order Dryden filters; facts §1.5), W20 = ``w20_mps`` (m/s, written in ft/s), the
    exceedance curve ``severity`` (0..7 or a :data:`JSBSIM_SEVERITY` level name), and a seed for
    this FDM's own turbulence generator (``atmosphere/randomseed``).

    Call it after the aircraft's last ``run_ic`` (e.g. after ``start_trimmed``): ``run_ic`` with
    the turbulence on makes the state NaN in JSBSim 1.3.3 (call :func:`disable_jsbsim_dryden`
    before any later ``run_ic``). Each FDM draws from its own generator, so separate aircraft get
    independent turbulence (no spatial correlation; use :class:`CoherentTurbulenceField` for
    that). JSBSim evaluates the intensities at the altitude ASL (:func:`jsbsim_milspec_params`).

    The seed takes effect when written (a fresh generator; ``run_ic`` does not reset it, and
    nothing is drawn while the severity is 0), so the same seed gives the same sequence for the
    same flight. It must fit a C ``int`` (0 .. 2**31 - 1).

    In calm air the initial conditions leave a round-off steady wind whose direction sets JSBSim's
    gust axes (``psiw``); a steady wind below 1e-6 ft/s is therefore reset to exactly 0 (psiw 0:
    u north, v east), matching :class:`CoherentTurbulenceField`. A real steady wind is left as it
    is (see the module docstring for how JSBSim then orients the gusts).

    Raises ValueError for bad arguments, KeyError for missing properties and RuntimeError when a
    write does not read back.
    """
    if isinstance(severity, str):
        if severity not in JSBSIM_SEVERITY:
            raise ValueError(f"unknown turbulence level {severity!r}; use {list(JSBSIM_SEVERITY)}")
        severity = JSBSIM_SEVERITY[severity]
    if not (isinstance(severity, int | np.integer) and 0 <= severity <= 7):
        raise ValueError(f"JSBSim severity must be an integer 0..7, got {severity!r}")
    if not (math.isfinite(w20_mps) and w20_mps >= 0.0):
        raise ValueError(f"W20 must be finite and >= 0 m/s, got {w20_mps}")
    if not (isinstance(seed, int | np.integer) and 0 <= seed < 2**31):
        raise ValueError(
            f"JSBSim seed must be an integer in 0 .. 2**31 - 1, got {seed!r} (JSBSim stores it in "
            "a C int; reduce 32-bit seeds such as testbed.seeds.int_seeds with % 2**31)"
        )
    catalog = _catalog(fdm)
    for name in (TURB_TYPE, TURB_W20, TURB_SEVERITY, TURB_SEED, WIND_PSI, *WIND_NED, *TURB_NED):
        if name not in catalog:
            raise KeyError(f"JSBSim has no property {name}")
    for name in (TURB_TYPE, TURB_W20, TURB_SEVERITY, TURB_SEED):
        if "W" not in catalog[name]:
            raise RuntimeError(f"JSBSim property {name} is not writable ({catalog[name]})")
    if any(not math.isfinite(float(fdm[p])) for p in TURB_NED):
        raise RuntimeError("JSBSim turbulence is NaN: was run_ic called with turbulence on?")
    steady = [float(fdm[p]) for p in WIND_NED]
    if math.hypot(*steady) < _CALM_FPS:
        for name in WIND_NED:
            _write(fdm, name, 0.0)
        _write(fdm, WIND_PSI, 0.0)
    _write(fdm, TURB_TYPE, TUSTIN)
    _write(fdm, TURB_W20, w20_mps / FT, tol=1e-12)
    _write(fdm, TURB_SEED, int(seed))
    _write(fdm, TURB_SEVERITY, int(severity))  # last: it switches the model on


def disable_jsbsim_dryden(fdm: jsbsim.FGFDMExec) -> None:
    """Switch JSBSim's internal turbulence off (severity 0), e.g. before a ``run_ic``."""
    _write(fdm, TURB_SEVERITY, 0)


# -- a coherent frozen field for the whole formation --------------------------------------------


def longitudinal_correlation(separation_m: ArrayLike, scale_m: float) -> Array:
    """f(r) = exp(-r / L): the two-point correlation of the Dryden u spectrum (facts §1.6)."""
    r = np.abs(np.asarray(separation_m, dtype=float))
    return np.exp(-r / scale_m)


def transverse_correlation(separation_m: ArrayLike, scale_m: float) -> Array:
    """g(r) = (1 - r / 2L) exp(-r / L): the two-point correlation of the Dryden v and w spectra
    (facts §1.6)."""
    r = np.abs(np.asarray(separation_m, dtype=float))
    return (1.0 - r / (2.0 * scale_m)) * np.exp(-r / scale_m)


COMPONENTS = ("u", "v", "w")
L_PER_SPACING = 24.0  # grid spacing of each component <= its L / 24
MIN_EXTENT_PER_L = 8.0  # extent >= 8 L_max
_SCALAR_POINTS = 16  # up to this many points, components() interpolates in plain floats
MIN_GRID, MAX_GRID = 64, 2048  # nodes per side; 2048^2 float64 = 32 MB per component


def _interpolation_loss(
    corr: Callable[[ArrayLike, float], Array], spacing_m: float, scale_m: float
) -> float:
    """Share of the variance bilinear interpolation loses, averaged over a grid cell: the
    interpolant sum_i a_i X_i of the 4 corner values has variance sum_ij a_i a_j rho(r_ij)."""
    s = (np.arange(32) + 0.5) / 32
    fx, fy = (a.ravel() for a in np.meshgrid(s, s))
    weights = np.array([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy])
    corners = np.array([(0, 0), (1, 0), (0, 1), (1, 1)], dtype=float)
    r = np.hypot(*(corners[:, None, :] - corners[None, :, :]).transpose(2, 0, 1)) * spacing_m
    var = np.einsum("ik,ij,jk->k", weights, corr(r, scale_m), weights)
    return float(1.0 - var.mean())


_AMPLITUDES: dict[tuple, tuple[Array, float]] = {}
"""Spectral amplitudes computed in this process (:func:`_amplitudes`); they depend on the
correlation, scale, intensity and grid only, not on the random draws, so the runs of a batch
worker share them (a run's field is bit for bit what a fresh process would synthesise)."""
MAX_AMPLITUDES = 6  # three components of two fields: at most ~50 MB at 1024^2 nodes


def _sampled_correlation(
    corr: Callable[[ArrayLike, float], Array], scale_m: float, n: int, spacing_m: float
) -> Array:
    """corr(r_ij, L) on the periodic n x n grid, r_ij the minimum-image distance
    hypot(d_i, d_j), d_i = min(i, n - i) dx. Evaluated on the (n // 2 + 1)^2 distinct distances
    and mirrored: the same values elementwise as on the whole grid (every element goes through
    the same ufuncs; tests hold it bit for bit), a quarter of the exponentials."""
    k = np.arange(n)
    d = np.arange(n // 2 + 1) * spacing_m  # min(i, n - i) * dx for i <= n / 2
    quarter = corr(np.hypot(d[:, None], d[None, :]), scale_m)
    index = np.minimum(k, n - k)
    return quarter[index[:, None], index[None, :]]


def _amplitudes(
    corr: Callable[[ArrayLike, float], Array],
    scale_m: float,
    sigma: float,
    n: int,
    spacing_m: float,
) -> tuple[Array, float]:
    """sqrt(lambda) sigma / n of :func:`_synthesise` (read-only n x n) and the clipped share of
    the spectrum, computed once per (corr, scale_m, sigma, n, spacing_m) in the process."""
    key = (corr, float(scale_m), float(sigma), int(n), float(spacing_m))
    hit = _AMPLITUDES.get(key)
    if hit is not None:
        return hit
    # the sampled correlation is real and even in both indices, so is its spectrum: take the
    # half spectrum and mirror it (saves memory at large n)
    half = fft.rfft2(_sampled_correlation(corr, scale_m, n, spacing_m)).real
    lam = np.empty((n, n))
    lam[:, : n // 2 + 1] = half
    lam[:, n // 2 + 1 :] = half[:, n // 2 - 1 : 0 : -1]
    del half
    clipped = max(0.0, float(-lam[lam < 0].sum() / lam.sum()))
    np.clip(lam, 0.0, None, out=lam)
    np.sqrt(lam, out=lam)
    lam *= sigma / n
    lam.flags.writeable = False
    while len(_AMPLITUDES) >= MAX_AMPLITUDES:
        _AMPLITUDES.pop(next(iter(_AMPLITUDES)))
    _AMPLITUDES[key] = (lam, clipped)
    return lam, clipped


_FIELDS: dict[tuple, tuple[Array, float, dict]] = {}
"""Fields synthesised in this process (:func:`_synthesise`), keyed by the spectrum's parameters
and the generator's exact state before the draws, with its state after them: a batch worker
that meets the same seed again (a sweep runs every point with the same seeds) takes the field
instead of drawing and transforming it again (about 35 ms per component at 512^2), and leaves the
generator where the draws would have (the field and every later draw are bit for bit a fresh
process's)."""
MAX_FIELD_BYTES = 128 * 2**20  # 64 components at 512^2 nodes: the seeds of a sweep's point


def _synthesise(
    corr: Callable[[ArrayLike, float], Array],
    scale_m: float,
    sigma: float,
    n: int,
    spacing_m: float,
    rng: np.random.Generator,
) -> tuple[Array, float]:
    """One periodic n x n Gaussian field with covariance sigma^2 corr(r, L) by circulant
    embedding: X = Re(FFT(sqrt(lambda / n^2) Z)) with lambda the FFT of the correlation sampled at
    the minimum-image distances and Z complex white noise (real and imaginary parts N(0, 1)).
    Returns the field (read-only) and the share of the spectrum clipped for being negative.
    Remembered per process (:data:`_FIELDS`)."""
    bits = rng.bit_generator
    key = (corr, float(scale_m), float(sigma), int(n), float(spacing_m),
           type(bits).__name__, repr(bits.state))  # fmt: skip
    hit = _FIELDS.get(key)
    if hit is not None:
        field, clipped, after = _FIELDS.pop(key)
        _FIELDS[key] = hit  # most recently used last
        bits.state = after
        return field, clipped
    lam, clipped = _amplitudes(corr, scale_m, sigma, n, spacing_m)
    z = np.empty((n, n), dtype=complex)
    z.real = rng.standard_normal((n, n))
    z.imag = rng.standard_normal((n, n))
    z *= lam
    z = fft.fft2_inplace(z)
    field = np.ascontiguousarray(z.real)
    field.flags.writeable = False
    held = sum(f.nbytes for f, _, _ in _FIELDS.values())
    while _FIELDS and held + field.nbytes > MAX_FIELD_BYTES:
        held -= _FIELDS.pop(next(iter(_FIELDS)))[0].nbytes
    if field.nbytes <= MAX_FIELD_BYTES:
        _FIELDS[key] = (field, clipped, bits.state)
    return field, clipped


def coherent_grid_sizes(
    params: MilSpecParams, extent_m: float, max_spacing_m: float | None = None
) -> list[int]:
    """Grid nodes per side of the u, v, w fields of a :class:`CoherentTurbulenceField` (the
    smallest power of two >= 64 with spacing <= min(max_spacing_m, L/24)); ValueError, with what
    to change, when the parameters are bad, the extent is under 8 L_max or a grid would need
    more than 2048^2 nodes. Cheap: scenario validation calls it before any field is built."""
    scales = (params.L_u, params.L_v, params.L_w)
    sigmas = (params.sigma_u, params.sigma_v, params.sigma_w)
    if not all(math.isfinite(x) and x > 0.0 for x in scales):
        raise ValueError(f"scale lengths must be > 0 m, got {scales}")
    if not all(math.isfinite(x) and x >= 0.0 for x in sigmas):
        raise ValueError(f"intensities must be >= 0 m/s, got {sigmas}")
    l_max = max(scales)
    if not (math.isfinite(extent_m) and extent_m >= MIN_EXTENT_PER_L * l_max):
        raise ValueError(
            f"field extent {extent_m} m is too small for a scale length of {l_max:.0f} m: "
            f"it must be >= {MIN_EXTENT_PER_L:g} L = {MIN_EXTENT_PER_L * l_max:.0f} m"
        )
    if max_spacing_m is not None and not (math.isfinite(max_spacing_m) and max_spacing_m > 0):
        raise ValueError(f"max_spacing_m must be > 0 m, got {max_spacing_m}")
    sizes = []
    for name, scale in zip(COMPONENTS, scales, strict=True):
        limit = scale / L_PER_SPACING
        if max_spacing_m is not None:
            limit = min(limit, max_spacing_m)
        n = MIN_GRID
        while extent_m / n > limit and n <= MAX_GRID:
            n *= 2
        if n > MAX_GRID:
            raise ValueError(
                f"component {name}: a {extent_m:.0f} m field with spacing <= {limit:.2f} m "
                f"(L = {scale:.1f} m) needs more than {MAX_GRID}^2 nodes; use a smaller "
                f"extent (>= {MIN_EXTENT_PER_L * l_max:.0f} m) or a larger max_spacing_m"
            )
        sizes.append(n)
    return sizes


class CoherentTurbulenceField:
    """One frozen turbulence field that every aircraft flies through, so neighbours feel
    correlated gusts (Taylor's frozen-field hypothesis, facts §1.6, §4.3).

    Three independent stationary Gaussian scalar fields (gust components u, v, w; axes in the
    module docstring, u along the horizontal mean wind or north if calm) live on periodic square
    grids in the horizontal plane, ``extent_m`` on a side. The field is constant in altitude: it
    is evaluated at the aircraft's north/east position only, which is reasonable for a formation
    spread over a few metres of height but ignores the decorrelation with height and the growth of
    L with height; the parameters should be those at the formation's mean height.

    Synthesis (circulant embedding): for each component the target correlation is sampled on the
    periodic grid (minimum-image distances), its 2-D FFT gives the spectrum (the eigenvalues of
    the circulant covariance; negative ones from the periodic wrap are clipped to 0, the clipped
    share is in :attr:`clipped_variance`), complex white noise is multiplied by the square root
    of the spectrum and transformed back; the real part is the field. Correlations (isotropic in
    the plane, an approximation for the anisotropic low-altitude Dryden model, facts §1.6): u uses
    f(r) = exp(-r/L_u), v and w use g(r) = (1 - r/2L) exp(-r/L) with L_v, L_w, in every
    horizontal direction. This is exact for u along the wind (what an aircraft flying up- or
    downwind sees) and for v, w across the track; the true u-across and v-along correlations of
    isotropic turbulence would be g and f instead.

    Grids: each component has its own grid of n^2 nodes over the same extent, n the smallest
    power of two (>= 64) with spacing extent/n <= min(``max_spacing_m``, L/24). At 100 m AGL
    (L_u = L_v = 263 m, L_w = 100 m) that is 512^2 nodes at 8 m for u and v and 1024^2 at 4 m for
    w: 12.6 MB kept, 46 MB peak while generating, about 0.2 s on one core; at 50 m AGL w needs
    2048^2 at 2 m (38 MB kept, 170 MB peak, 0.65 s).
    Bilinear interpolation between the nodes loses the sub-grid variance, on average
    :attr:`variance_loss` (about 0.55 dx/L for f and 0.83 dx/L for g, so <= 3.5 % of the
    variance with dx <= L/24), while the covariance between points farther apart than dx is kept:
    the realised correlation at r >= dx is about rho(r) / (1 - loss), and the variance of the gust
    difference between two aircraft r apart is 2 sigma^2 (1 - loss - rho(r)) instead of
    2 sigma^2 (1 - rho(r)). Lower ``max_spacing_m`` for formations closer than a few dx.
    ValueError if extent < 8 L_max or a grid would need more than 2048^2 nodes.

    ``rng`` is consumed here only (2 n^2 normal draws per component, u then v then w).
    """

    def __init__(
        self,
        params: MilSpecParams,
        rng: np.random.Generator,
        mean_wind_ned: ArrayLike,
        extent_m: float = 4096.0,
        max_spacing_m: float | None = None,
        kernels: str | None = None,
    ) -> None:
        sizes = coherent_grid_sizes(params, extent_m, max_spacing_m)
        # components() in a compiled kernel (the same bits) unless kernels="numpy"
        self._kernel: Callable | None = None
        self._use_kernel = use_kernels(kernels)
        sigmas = (params.sigma_u, params.sigma_v, params.sigma_w)
        scales = (params.L_u, params.L_v, params.L_w)
        wind = np.array(mean_wind_ned, dtype=float).reshape(-1)
        if wind.shape != (3,) or not np.all(np.isfinite(wind)):
            raise ValueError(f"mean wind must be 3 finite NED components, got {mean_wind_ned}")
        self.params = params
        self.mean_wind_ned: Array = wind
        self.extent_m = float(extent_m)
        self.grid_sizes: tuple[int, ...] = tuple(sizes)
        self.spacings_m: tuple[float, ...] = tuple(self.extent_m / n for n in sizes)
        speed = math.hypot(wind[0], wind[1])
        e_u = (wind[0] / speed, wind[1] / speed) if speed > 1e-9 else (1.0, 0.0)
        # rows: NED unit vectors of the u, v, w axes
        self.axes: Array = np.array([[e_u[0], e_u[1], 0.0], [-e_u[1], e_u[0], 0.0], [0, 0, 1.0]])
        kinds: tuple[Callable[[ArrayLike, float], Array], ...] = (
            longitudinal_correlation,
            transverse_correlation,
            transverse_correlation,
        )
        self._fields: list[Array] = []
        clipped, loss = [], []
        for sigma, scale, corr, n, dx in zip(
            sigmas, scales, kinds, sizes, self.spacings_m, strict=True
        ):
            field, share = _synthesise(corr, scale, sigma, n, dx, rng)
            self._fields.append(field)
            clipped.append(share)
            loss.append(_interpolation_loss(corr, dx, scale))
        self.clipped_variance: tuple[float, ...] = tuple(clipped)
        self.variance_loss: tuple[float, ...] = tuple(loss)
        self._sizes = np.array(self.grid_sizes, dtype=np.int64)
        self._spacings = np.array(self.spacings_m, dtype=float)
        if self._use_kernel:  # loaded (or compiled, once) now: not inside the first period
            self._load_kernel()

    @property
    def nbytes(self) -> int:
        """Memory held by the field (bytes)."""
        return sum(int(f.nbytes) for f in self._fields)

    def components(self, positions_ned_m: ArrayLike, t: float) -> Array:
        """Gust components (u, v, w) in m/s at ``k`` NED positions (m) at time ``t`` (s):
        shape (k, 3). The field moves with the horizontal mean wind W: the value at x is the
        initial field at x - W t (bilinear interpolation, periodic wrap); the down coordinate is
        ignored (the field is constant in altitude)."""
        if (self._use_kernel and type(positions_ned_m) is np.ndarray
                and positions_ned_m.dtype == np.float64 and positions_ned_m.ndim == 2
                and positions_ned_m.shape[1] == 3):  # fmt: skip
            kernel = self._kernel or self._load_kernel()
            out = np.empty((len(positions_ned_m), 3))
            wind = self.mean_wind_ned
            status = kernel(positions_ned_m, float(wind[0]), float(wind[1]), float(t),
                            *self._fields, self._sizes, self._spacings, out)  # fmt: skip
            if status == 0:
                return out
        p = np.atleast_2d(np.asarray(positions_ned_m, dtype=float))
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"positions must have shape (k, 3), got {p.shape}")
        xy = p[:, :2] - self.mean_wind_ned[None, :2] * float(t)
        if len(xy) <= _SCALAR_POINTS:
            return self._components_scalar(xy)
        out = np.empty((p.shape[0], 3))
        for c, (field, n, dx) in enumerate(
            zip(self._fields, self.grid_sizes, self.spacings_m, strict=True)
        ):
            g = xy / dx
            g0 = np.floor(g)
            fx, fy = (g - g0).T
            i0 = g0[:, 0].astype(np.int64) % n
            j0 = g0[:, 1].astype(np.int64) % n
            i1 = (i0 + 1) % n
            j1 = (j0 + 1) % n
            out[:, c] = (
                field[i0, j0] * ((1 - fx) * (1 - fy))
                + field[i1, j0] * (fx * (1 - fy))
                + field[i0, j1] * ((1 - fx) * fy)
                + field[i1, j1] * (fx * fy)
            )
        return out

    def _load_kernel(self) -> Callable:
        from testbed.loop_kernels import turbulence_kernel  # compiled or interpreted: here

        self._kernel = turbulence_kernel
        return turbulence_kernel

    def _components_scalar(self, xy: Array) -> Array:
        """:meth:`components` for a few points in plain floats: the same bilinear formula (and
        the same values up to rounding order), without numpy's per-call overhead, which
        dominates for a formation of a handful of aircraft sampled every tick."""
        out = np.empty((len(xy), 3))
        for k, (x, y) in enumerate(xy.tolist()):
            for c, (field, n, dx) in enumerate(
                zip(self._fields, self.grid_sizes, self.spacings_m, strict=True)
            ):
                gx, gy = x / dx, y / dx
                fx0, fy0 = math.floor(gx), math.floor(gy)
                fx, fy = gx - fx0, gy - fy0
                i0, j0 = int(fx0) % n, int(fy0) % n
                i1, j1 = (i0 + 1) % n, (j0 + 1) % n
                out[k, c] = (
                    field[i0, j0] * ((1 - fx) * (1 - fy))
                    + field[i1, j0] * (fx * (1 - fy))
                    + field[i0, j1] * ((1 - fx) * fy)
                    + field[i1, j1] * (fx * fy)
                )
        return out

    def sample(self, positions_ned_m: ArrayLike, t: float) -> Array:
        """Gust vectors (m/s, NED) at ``k`` NED positions (m) at time ``t`` (s): shape (k, 3).
        See :meth:`components`; the gust is u e_u + v e_v + w e_down. Turbulence only: the mean
        wind itself is not included (see :class:`testbed.environment.wind.WindModel`)."""
        return self.components(positions_ned_m, t) @ self.axes

    def predicted_correlation(self, component: str, separation_m: float) -> float:
        """The model's two-point correlation of ``component`` ('u', 'v' or 'w') between two
        points ``separation_m`` (m) apart horizontally, in any direction: f(r) with L_u for u,
        g(r) with L_v, L_w for v, w. The realised field departs from it through the bilinear
        interpolation (about rho / (1 - :attr:`variance_loss`) for r >= the grid spacing, see the
        class docstring) and, for r approaching extent/2, the periodic wrap."""
        p = self.params
        if component == "u":
            return float(longitudinal_correlation(separation_m, p.L_u))
        if component == "v":
            return float(transverse_correlation(separation_m, p.L_v))
        if component == "w":
            return float(transverse_correlation(separation_m, p.L_w))
        raise ValueError(f"component must be one of {COMPONENTS}, got {component!r}")
