"""Equations (4), (5), rho' and (10)-(12) against independent computations, and Proposition 2."""

from __future__ import annotations

import warnings

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from testbed.formation.barrier import barrier, barrier_denominator, barrier_ds, barrier_dsd
from testbed.formation.saturation import rho, rho_prime, rho_prime_apply, rho_sup, sigma


def test_sigma_rho_match_definition():
    x = np.array([3.0, -4.0, 12.0])
    nu1, nu2 = 25.0, 2.0
    expected_sigma = 1.0 / np.sqrt(25.0 + 2.0 * 169.0)
    assert np.isclose(sigma(x, nu1, nu2), expected_sigma, rtol=1e-15)
    assert np.allclose(rho(x, nu1, nu2), expected_sigma * x, rtol=1e-15)


def test_rho_prime_matches_central_differences(rng):
    nu1, nu2 = 250000.0, 1.0
    for m in (2, 3, 4, 7):
        for scale in (1.0, 100.0, 3000.0):
            x = rng.normal(scale=scale, size=m)
            h = 1e-6 * max(1.0, np.linalg.norm(x))
            fd = np.empty((m, m))
            for j in range(m):
                e = np.zeros(m)
                e[j] = h
                fd[:, j] = (rho(x + e, nu1, nu2) - rho(x - e, nu1, nu2)) / (2 * h)
            J = rho_prime(x, nu1, nu2)
            assert np.allclose(J, fd, rtol=1e-7, atol=1e-8 * np.abs(J).max())
            y = rng.normal(size=m)
            assert np.allclose(rho_prime_apply(x, y, nu1, nu2), J @ y, rtol=1e-12, atol=1e-18)


@settings(max_examples=200, deadline=None)
@given(
    x=arrays(np.float64, st.integers(2, 6), elements=st.floats(-1e6, 1e6)),
    nu1=st.floats(1e-3, 1e7),
    nu2=st.floats(1e-3, 1e3),
)
def test_rho_properties(x, nu1, nu2):
    r = rho(x, nu1, nu2)
    # bounded by sup ||rho|| = 1/sqrt(nu2), odd, and rho' symmetric positive definite
    assert np.linalg.norm(r) < rho_sup(nu2) * (1 + 1e-12)
    assert np.allclose(rho(-x, nu1, nu2), -r)
    J = rho_prime(x, nu1, nu2)
    assert np.allclose(J, J.T)
    # positive definite: eigenvalue sigma on x's orthogonal complement, and along x
    # sigma nu1 / (nu1 + nu2 ||x||^2) > 0 (too small for eigvalsh to resolve when ||x|| is huge)
    sig = float(sigma(x, nu1, nu2))
    xx = float(x @ x)
    along = sig * nu1 / (nu1 + nu2 * xx)
    assert along > 0
    assert np.allclose(J @ x, along * x, rtol=1e-9, atol=1e-12 * sig * np.sqrt(xx))
    y = np.zeros_like(x)
    y[0], y[1] = -x[1], x[0]  # orthogonal to x
    assert np.allclose(J @ y, sig * y, rtol=1e-9, atol=1e-12 * sig * np.sqrt(xx))


def _h_direct(s, sd, lo, hi):
    return (hi - sd) * (sd - lo) / ((hi - s) * (s - lo))


def test_barrier_and_partials_match_finite_differences(rng):
    lo, hi = 12.0, 25.0
    s = rng.uniform(lo + 0.3, hi - 0.3, size=200)
    sd = rng.uniform(lo + 0.3, hi - 0.3, size=200)
    assert np.allclose(barrier(s, sd, lo, hi), _h_direct(s, sd, lo, hi), rtol=1e-12)
    eps = 1e-6
    fd_s = (_h_direct(s + eps, sd, lo, hi) - _h_direct(s - eps, sd, lo, hi)) / (2 * eps)
    fd_sd = (_h_direct(s, sd + eps, lo, hi) - _h_direct(s, sd - eps, lo, hi)) / (2 * eps)
    assert np.allclose(barrier_ds(s, sd, lo, hi), fd_s, rtol=1e-6)
    assert np.allclose(barrier_dsd(s, sd, lo, hi), fd_sd, rtol=1e-6, atol=1e-9)
    # the printed forms (11) and (12)
    d = (hi - s) * (s - lo)
    h = _h_direct(s, sd, lo, hi)
    assert np.allclose(barrier_ds(s, sd, lo, hi), -(hi + lo - 2 * s) / d * h, rtol=1e-12)
    assert np.allclose(barrier_dsd(s, sd, lo, hi), (hi + lo - 2 * sd) / d, rtol=1e-10, atol=1e-14)


def test_barrier_limits_when_bounds_are_infinite():
    s, sd = np.array([14.0, 20.0]), np.array([18.0, 15.0])
    inf = np.inf
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.array_equal(barrier(s, sd, -inf, inf), [1.0, 1.0])
        assert np.array_equal(barrier_ds(s, sd, -inf, inf), [0.0, 0.0])
        assert np.array_equal(barrier_dsd(s, sd, -inf, inf), [0.0, 0.0])
    # one-sided: the limit of (10)-(12) as the other bound goes to infinity
    lo, big = 10.0, 1e12
    assert np.allclose(barrier(s, sd, lo, inf), _h_direct(s, sd, lo, big), rtol=1e-9)
    assert np.allclose(barrier_ds(s, sd, lo, inf), barrier_ds(s, sd, lo, big), rtol=1e-9)
    assert np.allclose(barrier_dsd(s, sd, lo, inf), barrier_dsd(s, sd, lo, big), rtol=1e-9)
    hi = 30.0
    assert np.allclose(barrier(s, sd, -inf, hi), _h_direct(s, sd, -big, hi), rtol=1e-9)
    assert np.allclose(barrier_dsd(s, sd, -inf, hi), barrier_dsd(s, sd, -big, hi), rtol=1e-9)


def test_proposition2_positivity_on_dense_grid():
    """h + (s - s_d) dh/ds > 0 and h, dh/ds_d finite on S x S_d (Proposition 2)."""
    for lo, hi in ((12.0, 25.0), (0.5, 3.0), (15.0, 15.5), (10.0, np.inf), (-np.inf, 22.0)):
        s_lo = lo if np.isfinite(lo) else hi - 40.0
        s_hi = hi if np.isfinite(hi) else lo + 40.0
        span = s_hi - s_lo
        s = np.linspace(s_lo + 1e-6 * span, s_hi - 1e-6 * span, 801)
        sd = np.linspace(s_lo + 1e-3 * span, s_hi - 1e-3 * span, 801)
        S, SD = np.meshgrid(s, sd)
        den = barrier_denominator(S, SD, lo, hi)
        assert np.all(den > 0), (lo, hi, den.min())
        assert np.all(np.isfinite(barrier(S, SD, lo, hi)))
        assert np.all(np.isfinite(barrier_dsd(S, SD, lo, hi)))
        direct = barrier(S, SD, lo, hi) + (S - SD) * barrier_ds(S, SD, lo, hi)
        assert np.allclose(den, direct, rtol=1e-9)
