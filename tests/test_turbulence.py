"""Turbulence: MIL-F-8785C parameters against the facts sheet, the coherent frozen field's
statistics against its target correlations, and JSBSim's internal Dryden model against the
formula it implements (environment_facts.md §1.3-1.6).

Tolerances are about 3 standard deviations of the sampling error, measured over independent
realisations (numbers in each test), plus the documented bias of the field's bilinear
interpolation where it applies. Seeds are fixed, so the results are reproducible.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from testbed.environment import (
    JSBSIM_SEVERITY,
    LEVELS,
    CoherentTurbulenceField,
    MilSpecParams,
    configure_jsbsim_dryden,
    disable_jsbsim_dryden,
    jsbsim_milspec_params,
    longitudinal_correlation,
    milspec_low_altitude,
    transverse_correlation,
    wind_ned,
)
from testbed.geodesy import Origin
from testbed.plants.jsbsim_aircraft import JSBSimAircraft, Trim, start_trimmed
from testbed.units import FT

# The paper scenarios: origin 300 m above sea level, the formation 100 m above it at 18 m/s
# (scenarios/paper_2019_*.yaml), so JSBSim evaluates its turbulence at 400 m ASL.
ORIGIN = Origin(38.05, -84.60, 300.0)
HEIGHT_AGL_M = 100.0
AIRSPEED_MPS = 18.0
LIGHT = milspec_low_altitude(HEIGHT_AGL_M, LEVELS["light"])
MEAN_WIND = wind_ned(6.0, 240.0)  # from WSW: the u axis points toward 060 deg
N_FIELDS = 16


# -- MIL-F-8785C parameters -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("h", "l_u", "sigma_u"),
    [(50.0, 202.0, 1.23), (100.0, 263.0, 1.07), (150.0, 287.0, 0.96), (300.0, 305.0, 0.78)],
)
def test_milspec_low_altitude_matches_the_facts_sheet(h, l_u, sigma_u):
    p = milspec_low_altitude(h, LEVELS["light"])  # facts §1.4 table, light
    assert p.sigma_w == pytest.approx(0.77, rel=0.02)
    assert p.sigma_u == pytest.approx(sigma_u, rel=0.02)
    assert p.sigma_v == p.sigma_u
    assert p.L_u == pytest.approx(l_u, rel=0.02)
    assert p.L_v == p.L_u
    assert p.L_w == pytest.approx(h, rel=1e-12)


def test_milspec_levels_scale_the_intensities_and_clip_low_heights():
    light = milspec_low_altitude(100.0, LEVELS["light"])
    severe = milspec_low_altitude(100.0, LEVELS["severe"])
    assert severe.sigma_w == pytest.approx(2.32, rel=0.01)  # facts §1.4
    assert severe.sigma_u / light.sigma_u == pytest.approx(23.2 / 7.7)
    assert milspec_low_altitude(0.0, 7.7) == milspec_low_altitude(10 * FT, 7.7)  # 10 ft clip
    with pytest.raises(ValueError, match="low-altitude"):
        milspec_low_altitude(400.0, 7.7)


def test_jsbsim_formula_uses_the_low_altitude_model_below_1000_ft_and_blends_above():
    assert jsbsim_milspec_params(250.0, 7.7, 3) == milspec_low_altitude(250.0, 7.7)
    p = jsbsim_milspec_params(400.0, LEVELS["light"], JSBSIM_SEVERITY["light"])
    # by hand: h = 1312.3 ft, L = 1000 + 0.3123 * 750 ft, sigma blended from 0.1 W20 = 2.526 ft/s
    # toward the light curve at 1312 ft (6.6 + 812/1250 * 0.3 = 6.795 ft/s)
    h = 400.0 / FT
    frac = (h - 1000) / 1000
    w20 = 7.7 / FT
    sigma = (0.1 * w20 + frac * (6.6 + (h - 500) / 1250 * 0.3 - 0.1 * w20)) * FT
    assert p.L_u == p.L_v == p.L_w == pytest.approx((1000 + 750 * frac) * FT, rel=1e-12)
    assert p.sigma_u == p.sigma_v == p.sigma_w == pytest.approx(sigma, rel=1e-12)
    assert p.sigma_w == pytest.approx(1.176, abs=1e-3) and p.L_w == pytest.approx(376.2, abs=0.1)
    # continuous at 1000 ft (L = 1000 ft, sigma_u = sigma_w) and 2000 ft (1750 ft, table)
    lo, hi = jsbsim_milspec_params(1000 * FT, 7.7, 3), jsbsim_milspec_params(1000.001 * FT, 7.7, 3)
    assert hi.L_w == pytest.approx(lo.L_w, rel=1e-5)
    assert hi.sigma_w == pytest.approx(lo.sigma_u, rel=1e-5)
    top = jsbsim_milspec_params(2000 * FT, 7.7, 3)
    assert top.L_u == pytest.approx(1750 * FT)
    assert top.sigma_u == pytest.approx((6.9 + 0.5 * 250 / 2000) * FT, rel=1e-12)
    assert jsbsim_milspec_params(400.0, 7.7, 0).sigma_w == 0.0


# -- the coherent field -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def fields() -> list[CoherentTurbulenceField]:
    """16 independent realisations at 100 m AGL, light, in a 6 m/s wind (about 6 s)."""
    return [
        CoherentTurbulenceField(LIGHT, np.random.default_rng(1000 + k), MEAN_WIND)
        for k in range(N_FIELDS)
    ]


def random_points(rng: np.random.Generator, k: int) -> np.ndarray:
    return np.column_stack([rng.uniform(0.0, 4096.0, (k, 2)), np.full(k, -HEIGHT_AGL_M)])


def test_field_grid_memory_and_axes(fields):
    f = fields[0]
    assert f.grid_sizes == (512, 512, 1024) and f.spacings_m == (8.0, 8.0, 4.0)
    assert f.nbytes == 12 * 2**20  # 12.6 MB
    assert max(f.clipped_variance) < 1e-6
    assert max(f.variance_loss) < 0.036  # dx <= L/24 (class docstring)
    np.testing.assert_allclose(f.axes[0], MEAN_WIND / np.linalg.norm(MEAN_WIND), atol=1e-12)
    np.testing.assert_allclose(f.axes @ f.axes.T, np.eye(3), atol=1e-12)
    assert np.cross(f.axes[0], f.axes[1]) @ [0, 0, 1] == pytest.approx(1.0)  # u, v, down
    x = random_points(np.random.default_rng(1), 50)
    np.testing.assert_allclose(f.sample(x, 3.0), f.components(x, 3.0) @ f.axes, atol=1e-15)
    calm = CoherentTurbulenceField(LIGHT, np.random.default_rng(0), np.zeros(3))
    np.testing.assert_array_equal(calm.axes, np.eye(3))  # u north, v east when calm


def test_field_sigma_of_each_component(fields):
    """Pooled over 16 fields x 20000 points. Per-field sd of sigma (measured over these 16):
    5 % (u), 3.6 % (v), 1 % (w), so 1.3 % / 0.9 % / 0.3 % for the pool; interpolation lowers
    sigma by <= 1.8 %. Tolerance 10 %."""
    rng = np.random.default_rng(7)
    values = np.vstack([f.components(random_points(rng, 20000), 0.0) for f in fields])
    sigma = np.sqrt((values**2).mean(axis=0))
    target = np.array([LIGHT.sigma_u, LIGHT.sigma_v, LIGHT.sigma_w])
    np.testing.assert_allclose(sigma, target, rtol=0.10)
    assert np.abs(values.mean(axis=0)).max() < 0.1 * target.min()


@pytest.mark.parametrize("direction", ["along", "across"])
def test_field_correlation_against_separation(fields, direction):
    """Two-point correlations along and across the mean wind at 10-200 m against f / g.

    Per-field sd (over these 16 fields) is <= 0.005 at 10 m, 0.016 at 50 m, 0.03 at 100 m and
    0.05 at 200 m, i.e. 4x less for the pool; the bilinear interpolation raises the realised
    correlation by about rho * loss / (1 - loss) <= 0.03. Tolerance 0.05 up to 100 m, 0.08 at
    200 m."""
    rng = np.random.default_rng(11)
    axis = 0 if direction == "along" else 1
    for r, tol in ((10.0, 0.05), (50.0, 0.05), (100.0, 0.05), (200.0, 0.08)):
        num = np.zeros(3)
        den_a = np.zeros(3)
        den_b = np.zeros(3)
        for f in fields:
            x = random_points(rng, 20000)
            a = f.components(x, 0.0)
            b = f.components(x + r * f.axes[axis], 0.0)
            num += (a * b).sum(axis=0)
            den_a += (a * a).sum(axis=0)
            den_b += (b * b).sum(axis=0)
        measured = num / np.sqrt(den_a * den_b)
        predicted = [fields[0].predicted_correlation(c, r) for c in "uvw"]
        np.testing.assert_allclose(measured, predicted, atol=tol, err_msg=f"r = {r} m")
    f = fields[0]
    assert f.predicted_correlation("u", 263.0) == pytest.approx(math.exp(-263 / LIGHT.L_u))
    assert f.predicted_correlation("w", 100.0) == pytest.approx(0.5 * math.exp(-1.0))
    with pytest.raises(ValueError):
        f.predicted_correlation("x", 1.0)


def fitted_scale(acf: np.ndarray, lags_m: np.ndarray, model, scale_m: float) -> float:
    """Least-squares fit of model(lag, L) to an autocorrelation over lags <= 2 L."""
    sel = lags_m <= 2 * scale_m
    res = minimize_scalar(
        lambda s: float(((acf[sel] - model(lags_m[sel], s)) ** 2).sum()),
        bounds=(0.2 * scale_m, 5 * scale_m),
        method="bounded",
    )
    return float(res.x)


def test_time_series_seen_by_a_moving_aircraft_has_the_dryden_scale(fields):
    """32 aircraft per field fly at 18 m/s airspeed on heading 030 in the 6 m/s wind for 1000 s
    (sampled at 2 Hz through the advected field); the autocorrelation of u fitted with
    exp(-V tau / L) gives L_u, that of w fitted with g(V tau) gives L_w.

    The fitted L of one field scatters by 16 % (u) and 4 % (w) (sd over 16 fields); the pool of
    16 fields by about 4 % and 1 %. Four other seed sets gave L_u / L_u,target = 1.01-1.09 and
    L_w / L_w,target = 1.04-1.07 (interpolation biases L up by a few %). Tolerance 15 %."""
    rng = np.random.default_rng(5)
    heading = math.radians(30.0)
    air = AIRSPEED_MPS * np.array([math.cos(heading), math.sin(heading), 0.0])
    dt, steps = 0.5, 2000
    max_lag = int(2 * LIGHT.L_u / AIRSPEED_MPS / dt) + 1
    num, den = np.zeros((2, max_lag)), np.zeros(2)
    for f in fields:
        x0 = random_points(rng, 32)
        series = np.array(
            [f.components(x0 + (MEAN_WIND + air) * (k * dt), k * dt) for k in range(steps)]
        )
        for i, c in enumerate((0, 2)):
            x = series[:, :, c]
            num[i] += [(x[: steps - m] * x[m:]).mean() for m in range(max_lag)]
            den[i] += (x * x).mean()
    acf = num / den[:, None]
    lags_m = AIRSPEED_MPS * dt * np.arange(max_lag)
    l_u = fitted_scale(acf[0], lags_m, longitudinal_correlation, LIGHT.L_u)
    l_w = fitted_scale(acf[1], lags_m, transverse_correlation, LIGHT.L_w)
    assert l_u == pytest.approx(LIGHT.L_u, rel=0.15)
    assert l_w == pytest.approx(LIGHT.L_w, rel=0.15)
    # e-folding time of u: L_u / V (first crossing of 1/e, interpolated linearly)
    k = int(np.argmax(acf[0] < 1 / math.e))
    a0, a1 = acf[0][k - 1], acf[0][k]
    tau_e = dt * (k - 1 + (a0 - 1 / math.e) / (a0 - a1))
    assert tau_e == pytest.approx(LIGHT.L_u / AIRSPEED_MPS, rel=0.15)


def test_field_is_advected_with_the_mean_wind(fields):
    f = fields[0]
    x = random_points(np.random.default_rng(3), 200)
    for t in (0.0, 1.0, 37.5, 1234.0, 1e5):
        np.testing.assert_allclose(f.sample(x, t), f.sample(x - MEAN_WIND * t, 0.0), atol=1e-12)
    # periodic wrap: one extent away is the same point
    np.testing.assert_allclose(
        f.sample(x + np.array([4096.0, -8192.0, 0.0]), 0.0), f.sample(x, 0.0), atol=1e-12
    )
    # constant in altitude
    np.testing.assert_array_equal(f.sample(x + np.array([0.0, 0.0, -50.0]), 2.0), f.sample(x, 2.0))


def test_field_is_deterministic_in_the_seed():
    x = random_points(np.random.default_rng(3), 100)
    a = CoherentTurbulenceField(LIGHT, np.random.default_rng(42), MEAN_WIND).sample(x, 5.0)
    b = CoherentTurbulenceField(LIGHT, np.random.default_rng(42), MEAN_WIND).sample(x, 5.0)
    c = CoherentTurbulenceField(LIGHT, np.random.default_rng(43), MEAN_WIND).sample(x, 5.0)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.5


def test_field_rejects_grids_that_cannot_represent_the_scales():
    with pytest.raises(ValueError, match="extent"):
        CoherentTurbulenceField(LIGHT, np.random.default_rng(0), MEAN_WIND, extent_m=2000.0)
    low = milspec_low_altitude(3.0, 7.7)  # L_w = 10 ft: a 4 km grid would need 0.13 m cells
    with pytest.raises(ValueError, match="nodes"):
        CoherentTurbulenceField(low, np.random.default_rng(0), MEAN_WIND)
    with pytest.raises(ValueError, match="max_spacing_m"):
        CoherentTurbulenceField(LIGHT, np.random.default_rng(0), MEAN_WIND, max_spacing_m=0.0)
    bad = MilSpecParams(1.0, 1.0, 1.0, 100.0, 100.0, -1.0)
    with pytest.raises(ValueError, match="scale"):
        CoherentTurbulenceField(bad, np.random.default_rng(0), MEAN_WIND)
    fine = CoherentTurbulenceField(LIGHT, np.random.default_rng(0), MEAN_WIND, max_spacing_m=4.0)
    assert fine.spacings_m == (4.0, 4.0, 4.0)


# -- JSBSim's internal Dryden model ----------------------------------------------------------

TURB_NED = ("atmosphere/turb-north-fps", "atmosphere/turb-east-fps", "atmosphere/turb-down-fps")
INTEGRATORS = tuple(
    f"simulation/integrator/{k}"
    for k in (
        "rate/rotational",
        "rate/translational",
        "position/rotational",
        "position/translational",
    )
)


@cache
def x8_trim() -> Trim:
    return JSBSimAircraft("skywalker_x8", origin=ORIGIN).trim(AIRSPEED_MPS, ORIGIN.alt_m + 100.0)


def captive_x8(seed: int) -> JSBSimAircraft:
    """A trimmed X8 100 m above the paper origin (400 m ASL) at 18 m/s, heading north, held
    captive: JSBSim's integrators are switched off (type 0), so the aircraft keeps its trimmed
    position, altitude and airspeed while every model, FGWinds included, still runs each step.

    Why captive: left alone, the trimmed X8 in turbulence diverges within minutes, and flown with
    a simple pitch/roll/speed hold its altitude wandered by +-20 m (sigma changes by 0.1 m/s per
    15 m there). In 4 such free flights of 3000 s the north and down sigmas were within 13 % of
    the formula but the east (v) sigma came out 7-41 % high (1.26-1.65 m/s against 1.18), which
    the captive runs do not show. The cause was not pinned down: the Tustin filters' coefficients
    follow the airspeed, and an offline replica of the recursion fed the recorded airspeed is
    inflated too, but in w as well, which JSBSim's output is not."""
    a = JSBSimAircraft("skywalker_x8", origin=ORIGIN)
    start_trimmed(a, x8_trim(), np.array([0.0, 0.0, -HEIGHT_AGL_M]), 0.0)
    for name in INTEGRATORS:
        a.fdm[name] = 0
        assert a.fdm[name] == 0
    configure_jsbsim_dryden(a.fdm, LEVELS["light"], "light", seed)
    return a


def turbulence_series(a: JSBSimAircraft, seconds: float) -> np.ndarray:
    """JSBSim's turbulence velocity (m/s, NED) after each step."""
    pm = a.fdm.get_property_manager()
    nodes = [pm.get_node(p, False) for p in TURB_NED]
    out = np.empty((round(seconds / a.dt), 3))
    for k in range(out.shape[0]):
        a.run()
        out[k] = [n.get_double_value() for n in nodes]
    return out * FT


def test_jsbsim_dryden_sigma_matches_the_formula_at_its_asl_altitude():
    """3000 s of light Tustin turbulence at 400 m ASL (100 m AGL over 300 m terrain).

    JSBSim uses the altitude ASL, 1312 ft, in its 1000-2000 ft blend: sigma = 1.176 m/s and
    L = 376 m for all three components (:func:`jsbsim_milspec_params`), where MIL-F-8785C at
    100 m AGL gives sigma_u = sigma_v = 1.07 m/s, sigma_w = 0.77 m/s (+53 % for w), L_w = 100 m.
    Sampling: with L/V = 21 s, 3000 s is about 70 correlation times; 12 independent 3000 s runs
    (seeds 10-21) gave per-run sd of sigma 5.2 % (north), 6.9 % (east), 4.8 % (down), mean
    ratios to the formula 0.99 / 1.01 / 1.01. Tolerance 15 % (3 sd of the pooled horizontal
    sigma, 3.1 sd of the vertical)."""
    a = captive_x8(seed=1234)
    assert a.fdm["position/h-sl-meters"] == pytest.approx(400.0, abs=1e-3)
    assert a.fdm["atmosphere/psiw-rad"] == 0.0  # calm: u north, v east
    series = turbulence_series(a, 3000.0)
    assert a.fdm["position/h-sl-meters"] == pytest.approx(400.0, abs=1e-3)  # still captive
    jsb = jsbsim_milspec_params(400.0, LEVELS["light"], JSBSIM_SEVERITY["light"])
    sigma_h = math.sqrt(float((series[:, :2] ** 2).mean()))
    sigma_w = math.sqrt(float((series[:, 2] ** 2).mean()))
    assert sigma_h == pytest.approx(jsb.sigma_u, rel=0.15)
    assert sigma_w == pytest.approx(jsb.sigma_w, rel=0.15)
    # ... which is not what MIL-F-8785C gives at the true height above ground
    assert sigma_w > 1.3 * LIGHT.sigma_w


def test_jsbsim_turbulence_seed_is_reproducible():
    a = turbulence_series(captive_x8(seed=7), 20.0)
    b = turbulence_series(captive_x8(seed=7), 20.0)
    c = turbulence_series(captive_x8(seed=8), 20.0)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a).max() > 0.1
    assert np.abs(a - c).max() > 0.1


def test_configure_jsbsim_dryden_reads_back_and_rejects_bad_input():
    a = captive_x8(seed=5)
    f = a.fdm
    assert f["atmosphere/turb-type"] == 4
    assert f["atmosphere/turbulence/milspec/severity"] == JSBSIM_SEVERITY["light"]
    assert f["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] == pytest.approx(7.7 / FT)
    assert f["atmosphere/randomseed"] == 5
    with pytest.raises(ValueError, match="seed"):
        configure_jsbsim_dryden(f, 7.7, 3, 2**31)  # would wrap to INT_MIN inside JSBSim
    with pytest.raises(ValueError, match="level"):
        configure_jsbsim_dryden(f, 7.7, "extreme", 1)
    with pytest.raises(ValueError, match="severity"):
        configure_jsbsim_dryden(f, 7.7, 9, 1)


def test_jsbsim_run_ic_with_turbulence_on_gives_nan_unless_disabled_first():
    """JSBSim 1.3.3 quirk: RunIC steps the models with dt = 0 and the Dryden filters divide by
    it, so a run_ic with the turbulence on makes the state NaN."""
    a = captive_x8(seed=3)
    a.run()
    disable_jsbsim_dryden(a.fdm)
    a.fdm.run_ic()
    assert all(math.isfinite(a.fdm[p]) for p in (*TURB_NED, "velocities/vt-fps"))
    configure_jsbsim_dryden(a.fdm, LEVELS["light"], "light", 3)
    a.run()
    a.fdm.run_ic()
    assert math.isnan(a.fdm["velocities/vt-fps"])
    with pytest.raises(RuntimeError, match="NaN"):
        configure_jsbsim_dryden(a.fdm, LEVELS["light"], "light", 3)


@pytest.mark.parametrize("n", [64, 128, 512, 1024, 2048])
@pytest.mark.parametrize("corr", [longitudinal_correlation, transverse_correlation])
def test_sampled_correlation_is_the_whole_grid_evaluation_bit_for_bit(n, corr):
    """The quarter grid mirrored (what the synthesis samples) against every node evaluated:
    a wrong mirror index (n - i off by one), a wrong distance or a quarter whose ufuncs round
    differently from the whole grid's changes bits."""
    from testbed.environment.turbulence import _sampled_correlation

    spacing = 4096.0 / n
    scale = 100.0 if n >= 1024 else 263.0
    d = np.minimum(np.arange(n), n - np.arange(n)) * spacing
    whole = corr(np.hypot(d[:, None], d[None, :]), scale)
    sampled = _sampled_correlation(corr, scale, n, spacing)
    assert sampled.shape == (n, n) and sampled.flags.c_contiguous
    assert np.array_equal(sampled.view(np.uint64), whole.view(np.uint64))
