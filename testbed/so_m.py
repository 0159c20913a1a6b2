"""Small geometry on SO(m) shared by the plants and the leaders.

``expm_so`` is the exponential map so(m) -> SO(m), batched over a leading axis: closed forms for
m = 2 (a planar rotation) and m = 3 (Rodrigues' formula), and for m >= 4 scaling and squaring of a
Taylor series truncated below rounding error. (scipy.linalg.expm gives the same result, but its
LAPACK Pade solve was measured at 5 ms per call on a loaded 2-core machine, against ~0.1 ms for
this pure-numpy form; the plant calls it every control update.) The result is orthogonal to
rounding error, so products of exponentials stay on SO(m).

``velocity_frames`` runs in a compiled kernel (:func:`testbed.loop_kernels.
velocity_frames_kernel`, the same bits) unless ``TESTBED_KERNELS=numpy``
(:data:`testbed.arrays.KERNELS`); :func:`velocity_frames_reference` is the numpy reference.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from testbed.arrays import KERNELS, clamp, row_norms

Array = NDArray[np.float64]


def expm_so(W: Array) -> Array:
    """exp(W) for skew-symmetric W of shape (..., m, m)."""
    W = np.asarray(W, dtype=float)
    m = W.shape[-1]
    if m == 2:
        a = W[..., 1, 0]
        c, s = np.cos(a), np.sin(a)
        out = np.empty(W.shape)
        out[..., 0, 0], out[..., 0, 1] = c, -s
        out[..., 1, 0], out[..., 1, 1] = s, c
        return out
    if m == 3:
        w = np.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], axis=-1)
        theta = np.sqrt(np.einsum("...i,...i->...", w, w))
        # sin(t)/t and (1 - cos t)/t^2 = sinc(t/2)^2 / 2, both exact at t = 0 via np.sinc.
        a = np.sinc(theta / np.pi)[..., None, None]
        b = 0.5 * np.sinc(theta / (2 * np.pi))[..., None, None] ** 2
        return np.eye(3) + a * W + b * (W @ W)
    return _expm_taylor(W)


def _expm_taylor(W: Array) -> Array:
    """exp(W) by scaling W to 1-norm <= 1/4, a 13-term Taylor series, and squaring back."""
    norm = float(np.max(np.abs(W).sum(axis=-2))) if W.size else 0.0  # largest 1-norm in batch
    squarings = int(np.ceil(np.log2(norm / 0.25))) if norm > 0.25 else 0
    A = W / 2.0**squarings
    eye = np.broadcast_to(np.eye(W.shape[-1]), W.shape)
    term = eye
    out = eye.copy()
    for k in range(1, 14):  # truncation error <= 0.25^14 / 14! ~ 4e-20
        term = (term @ A) / k
        out = out + term
    for _ in range(squarings):
        out = out @ out
    return out


def expm_reference(W: Array) -> Array:
    """scipy's general matrix exponential (the independent reference used by the tests)."""
    import scipy.linalg  # here: the run path and the command line need no scipy for this

    return scipy.linalg.expm(W)


def planar_rotation(psi: Array, m: int) -> Array:
    """Rotation by psi (rad) in the e1-e2 plane of R^m, identity on the other axes; (..., m, m).

    For m = 3 in NED this is a yaw of psi about the down axis (north towards east).
    """
    psi = np.asarray(psi, dtype=float)
    out = np.zeros((*psi.shape, m, m))
    out[..., range(m), range(m)] = 1.0
    c, s = np.cos(psi), np.sin(psi)
    out[..., 0, 0], out[..., 0, 1] = c, -s
    out[..., 1, 0], out[..., 1, 1] = s, c
    return out


def plane_generator(m: int) -> Array:
    """J with planar_rotation(psi)' = planar_rotation(psi) @ J: J[1,0] = 1, J[0,1] = -1."""
    J = np.zeros((m, m))
    J[1, 0], J[0, 1] = 1.0, -1.0
    return J


def rotation_taking_e1_to(c: Array) -> Array:
    """A rotation R in SO(m) with R e1 = c / ||c||.

    For m = 3 it is the 3-2-1 (yaw, pitch) rotation with zero roll, the convention of Sec. VI for
    R_g; in other dimensions it is the smallest rotation, in the plane of e1 and c.
    """
    c = np.asarray(c, dtype=float)
    c = c / np.max(np.abs(c))
    c = c / np.linalg.norm(c)
    m = len(c)
    if m == 3:
        psi = np.arctan2(c[1], c[0])
        theta = np.arcsin(np.clip(-c[2], -1.0, 1.0))
        cp, sp_, ct, st = np.cos(psi), np.sin(psi), np.cos(theta), np.sin(theta)
        Rz = np.array([[cp, -sp_, 0.0], [sp_, cp, 0.0], [0.0, 0.0, 1.0]])
        Ry = np.array([[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]])
        return Rz @ Ry
    e1 = np.zeros(m)
    e1[0] = 1.0
    w = c - c[0] * e1
    sin_a = np.linalg.norm(w)
    if sin_a < 1e-15:
        return np.eye(m) if c[0] > 0 else planar_rotation(np.pi, m)
    w = w / sin_a
    cos_a = c[0]
    return (
        np.eye(m)
        + (cos_a - 1.0) * (np.outer(e1, e1) + np.outer(w, w))
        + sin_a * (np.outer(w, e1) - np.outer(e1, w))
    )


def velocity_frames(velocity: Array) -> Array:
    """R (n, 3, 3) with R e1 along each velocity (NED) and zero roll: yaw psi, then pitch theta
    (the 3-2-1 convention of Sec. VI for R_g and for an aircraft's unicycle attitude R_i)."""
    velocity = np.asarray(velocity, dtype=float)
    if _KERNEL is None or velocity.ndim != 2 or velocity.shape[1] != 3:
        return velocity_frames_reference(velocity)
    return velocity_frames_and_speeds(velocity)[0]


def velocity_frames_and_speeds(velocity: Array) -> tuple[Array, Array]:
    """(:func:`velocity_frames`, ``row_norms``) of (n, 3) velocities, in one pass."""
    velocity = np.asarray(velocity, dtype=float)
    if _KERNEL is None or velocity.ndim != 2 or velocity.shape[1] != 3:
        return velocity_frames_reference(velocity), row_norms(velocity)
    kernel = _KERNEL[0] or load_kernel()
    n = len(velocity)
    R, speed = np.empty((n, 3, 3)), np.empty(n)
    kernel(velocity, R, speed)
    return R, speed


def load_kernel():
    """The velocity-frames kernel, loaded (or compiled) now if it is not yet: its first use
    loads it otherwise, which a real-time caller (``testbed companion``) cannot afford inside a
    control period. None when :func:`velocity_frames` uses the numpy reference."""
    if _KERNEL is None:
        return None
    from testbed.loop_kernels import velocity_frames_kernel  # numba: imported on first use

    _KERNEL[0] = velocity_frames_kernel
    return velocity_frames_kernel


_KERNEL: list | None = [None] if KERNELS == "kernel" else None
"""[the compiled velocity-frames kernel, once loaded], or None for the numpy reference."""


def velocity_frames_reference(velocity: Array) -> Array:
    """:func:`velocity_frames` in numpy (the reference)."""
    velocity = np.asarray(velocity, dtype=float)
    psi = np.arctan2(velocity[:, 1], velocity[:, 0])
    speed = row_norms(velocity)
    theta = np.arcsin(clamp(-velocity[:, 2] / np.where(speed > 0, speed, 1.0), -1.0, 1.0))
    cp, sp, ct, st = np.cos(psi), np.sin(psi), np.cos(theta), np.sin(theta)
    R = np.zeros((len(psi), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 0, 2] = cp * ct, -sp, cp * st
    R[:, 1, 0], R[:, 1, 1], R[:, 1, 2] = sp * ct, cp, sp * st
    R[:, 2, 0], R[:, 2, 2] = -st, ct
    return R
