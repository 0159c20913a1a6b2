"""The smooth saturation of the formation law: sigma (4), rho (5) and rho' (its Jacobian).

All functions act on the last axis, so ``x`` may be one vector of shape (m,) or a stack of shape
(..., m), for example (n, m) for all agents or (2E, m) for all directed edges. Units follow ``x``
(metres for position errors); ``sigma`` has units 1/[x] when nu1 is in [x]^2.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def sigma(x: ArrayLike, nu1: float, nu2: float) -> NDArray[np.float64]:
    """Equation (4): sigma(x) = 1 / sqrt(nu1 + nu2 ||x||^2), shape (...)."""
    x = np.asarray(x, dtype=float)
    return 1.0 / np.sqrt(nu1 + nu2 * np.einsum("...i,...i->...", x, x))


def rho(x: ArrayLike, nu1: float, nu2: float) -> NDArray[np.float64]:
    """Equation (5): rho(x) = sigma(x) x, shape (..., m). Bounded by ``rho_sup(nu2)``."""
    x = np.asarray(x, dtype=float)
    return sigma(x, nu1, nu2)[..., None] * x


def rho_prime(x: ArrayLike, nu1: float, nu2: float) -> NDArray[np.float64]:
    """Jacobian of (5), d rho / d x = sigma I - nu2 sigma^3 x x^T, shape (..., m, m).

    Differentiating (4) gives d sigma / d x = -nu2 sigma^3 x^T, hence the rank-one correction.
    """
    x = np.asarray(x, dtype=float)
    s = sigma(x, nu1, nu2)
    eye = np.eye(x.shape[-1])
    return s[..., None, None] * eye - (nu2 * s**3)[..., None, None] * (
        x[..., :, None] * x[..., None, :]
    )


def rho_prime_apply(x: ArrayLike, y: ArrayLike, nu1: float, nu2: float) -> NDArray[np.float64]:
    """rho'(x) y without forming the matrix: sigma y - nu2 sigma^3 x (x^T y), shape (..., m).

    This is the form used in (8), where rho' multiplies a velocity difference.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    s = sigma(x, nu1, nu2)
    xy = np.einsum("...i,...i->...", x, y)
    return s[..., None] * y - (nu2 * s**3 * xy)[..., None] * x


def rho_sup(nu2: float) -> float:
    """sup_x ||rho(x)|| = 1 / sqrt(nu2), approached as ||x|| -> infinity (used by Proposition 1)."""
    return 1.0 / float(np.sqrt(nu2))
